//! A recording's summary (what `inspect` and `scan` report, read without
//! converting it) agrees with its conversion, in every format: on synthetic
//! corpora of all seven sources and on the real BEAT, ZEGGS and SHOW samples.
//! And the corpus `inspect` guesses for a file is the corpus it came from.

use std::path::{Path, PathBuf};

use gestadapt_dataset::inspect::{guess, inspect};
use gestadapt_dataset::source::Source;
use gestadapt_dataset::spec::{builtin_names, CorpusSpec};

use crate::common::{gestadapt, s, shared, BEAT_SAMPLE, ZEGGS_SAMPLE};

/// Files under `dir` (recursively) with the extension `extension`, sorted.
fn files_with_extension(dir: &Path, extension: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(dir) = pending.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else if path.extension().is_some_and(|e| e == extension) {
                found.push(path);
            }
        }
    }
    found.sort();
    found
}

/// The summary and the conversion of one recording tell the same story:
/// segments, 15 Hz frames, native frames, frame rate and warnings. The
/// summary is taken first on the same source, so a conversion after it
/// (a BVH reopens its data lines) is checked too. Returns the segments.
fn summary_matches_conversion(path: &Path, spec: &CorpusSpec) -> Result<usize, String> {
    let mut source = Source::open(path, spec, None).map_err(|e| e.to_string())?;
    let summary = source.summary().map_err(|e| e.to_string())?;
    let takes = source.segments().map_err(|e| e.to_string())?;
    let name = path.display();
    assert!(summary.joints_missing.is_empty(), "{name}");
    assert_eq!(summary.segments, takes.len(), "{name}");
    let frames: u64 = takes.iter().map(|t| t.frames.len() as u64).sum();
    assert_eq!(summary.frames_15hz, frames, "{name}");
    for take in &takes {
        assert_eq!(take.source_frames, summary.source_frames, "{name}");
        assert_eq!(take.declared_frames, summary.declared_frames, "{name}");
        assert_eq!(take.frame_rate, summary.frame_rate, "{name}");
        assert_eq!(take.warnings, summary.warnings, "{name}");
    }
    // A fresh source converts to the same frames as the summarised one.
    let again = Source::open(path, spec, None).unwrap().segments().unwrap();
    assert_eq!(
        again.iter().map(|t| &t.frames).collect::<Vec<_>>(),
        takes.iter().map(|t| &t.frames).collect::<Vec<_>>(),
        "{name}"
    );
    Ok(takes.len())
}

#[test]
fn every_format_summarises_as_it_converts() {
    let dir = tempfile::tempdir().unwrap();
    let corpora = dir.path().join("corpora");
    let output = gestadapt(&["-q", "synth", "--out", s(&corpora), "--minutes", "0.5"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let model = corpora.join("models/smplx/SMPLX_SYNTHETIC.npz");
    let mut segmented = 0;
    for corpus in builtin_names() {
        let mut spec = CorpusSpec::find(corpus).unwrap();
        if let Some(smplx) = spec.smplx.as_mut() {
            smplx.model = model.clone();
        }
        let files = files_with_extension(&corpora.join(corpus), spec.format.extension());
        assert!(!files.is_empty(), "{corpus}: no recordings synthesised");
        let mut converted = 0;
        for path in &files {
            match summary_matches_conversion(path, &spec) {
                Ok(segments) => {
                    converted += 1;
                    segmented += usize::from(segments > 1);
                    let guessed = guess(path).unwrap();
                    assert_eq!(guessed.name, corpus, "{}", path.display());
                }
                // The one corrupt take the synthesiser writes on purpose
                // fails both ways, with the file named.
                Err(message) => {
                    assert!(path.ends_with("2_scott_0_3_3.bvh"), "{message}");
                    assert!(message.contains("2_scott_0_3_3.bvh"), "{message}");
                    let described = inspect(path, Some(&spec), None).unwrap_err();
                    assert_eq!(described.to_string(), message);
                }
            }
        }
        assert!(converted > 0, "{corpus}: nothing converted");
    }
    // TED-Expressive clips with undetected frames split into segments, so
    // the summary's segment arithmetic was exercised.
    assert!(segmented > 0, "no synthetic recording has several segments");
}

#[test]
fn real_samples_summarise_as_they_convert() {
    for (corpus, sample) in [("beat", BEAT_SAMPLE), ("zeggs", ZEGGS_SAMPLE)] {
        let Some(path) = shared("real_samples_summarise_as_they_convert", sample) else {
            return;
        };
        let spec = CorpusSpec::find(corpus).unwrap();
        assert_eq!(summary_matches_conversion(&path, &spec), Ok(1));
        assert_eq!(guess(&path).unwrap().name, corpus);
    }
    let Some(show) = shared(
        "real_samples_summarise_as_they_convert",
        "samples/show/seth_demo_all.pkl",
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("SMPLX_SYNTHETIC.npz");
    gestadapt_dataset::smplx::write_synthetic_model(&model).unwrap();
    let mut spec = CorpusSpec::find("show").unwrap();
    spec.smplx.as_mut().unwrap().model = model;
    assert_eq!(summary_matches_conversion(&show, &spec), Ok(1));
    assert_eq!(guess(&show).unwrap().name, "show");
}
