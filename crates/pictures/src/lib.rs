//! Pictures: [`plot`] draws the PNG figures of the reports (one plotters
//! wrapper, with an embedded font so text renders without system fonts), and
//! [`render`] draws skeleton motion as GIF, PNG frames or MP4 clips.

pub mod plot;
pub mod render;
