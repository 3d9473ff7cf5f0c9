//! The file formats the gesture corpora ship in, read (and where the project
//! writes them, written) without knowing anything of the dataset.
//!
//! [`bvh`] reads Biovision hierarchies, [`pickle`] Python pickles (the SMPL-X
//! parameter files of SHOW and Streamer, and the model files), [`npz`] NumPy
//! `.npy`/`.npz` archives, all into the n-d [`array`]s they hold; [`wav`]
//! RIFF/WAVE audio; [`atomic`]
//! writes a file under a temporary name and renames it, so no reader ever sees
//! a half-written one; [`limits`] holds the caps every reader checks a
//! header's claims against before it allocates. Nothing here depends on
//! another crate of gestadapt.

pub mod array;
pub mod atomic;
pub mod bvh;
pub mod limits;
pub mod npz;
pub mod pickle;
pub mod wav;
