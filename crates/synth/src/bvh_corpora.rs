//! The BVH corpora (BEAT, Trinity, ZEGGS) in their native release layouts
//! (see the crate docs for the files), with WAV audio of the same speech plan.

use std::path::{Path, PathBuf};

use crate::bvh::{self, BvhCorpus, Skeleton};
use crate::config::SynthConfig;
use crate::error::SynthError;
use crate::gesture::{self, GestureTrack, Pose, SpeechPlan};
use crate::output::{create_dir, interleave};
use crate::report::{CorruptFile, SynthCorpus, SynthReport, SynthTake};
use gestadapt_dataset::rng::SplitMix64;
use gestadapt_formats::wav::{self, SampleFormat};

/// A take to write: where, which skeleton, how long, which audio.
struct Plan<'a> {
    corpus: BvhCorpus,
    motion: PathBuf,
    audio: PathBuf,
    duration_s: f64,
    rate_hz: u32,
    channels: u16,
    format: SampleFormat,
    list: Option<&'a [(&'a str, &'a str)]>,
    /// Write `Frames: N.0`, as some raw BEAT takes do (beat2smpl README:
    /// `30_katya_1_1_1` and four others).
    frames_as_float: bool,
}

const LIST_INFO: &[(&str, &str)] = &[("ISFT", "gestadapt synth"), ("INAM", "synthetic take")];

/// The poses of a take at its native rate, its speech plan and audio.
fn synthesise_take(
    corpus: BvhCorpus,
    duration_s: f64,
    rate_hz: u32,
    seed: u64,
) -> (Vec<Pose>, Vec<f32>) {
    let fps = corpus.fps();
    let frames = (duration_s * fps).round() as usize;
    let mut rng = SplitMix64::new(seed);
    let plan = SpeechPlan::new(frames as f64 / fps, &mut rng);
    let track = GestureTrack::new(&plan, &mut rng);
    let poses = (0..frames).map(|i| track.pose(i as f64 / fps)).collect();
    let audio = gesture::speech_audio(&plan, rate_hz, &mut rng);
    (poses, audio)
}

fn write_take(plan: &Plan, poses: &[Pose], audio_mono: &[f32]) -> Result<SynthTake, SynthError> {
    for path in [&plan.motion, &plan.audio] {
        create_dir(path.parent().expect("take paths have a directory"))?;
    }
    let mut text = Skeleton::new(plan.corpus).file_text(poses);
    if plan.frames_as_float {
        let count = format!("\nFrames: {}\n", poses.len());
        text = text.replacen(&count, &format!("\nFrames: {}.0\n", poses.len()), 1);
    }
    bvh::write_text_atomic(&plan.motion, text.as_bytes())?;
    wav::write_wav(
        &plan.audio,
        plan.rate_hz,
        plan.channels,
        plan.format,
        &interleave(audio_mono, plan.channels),
        plan.list,
    )?;
    Ok(SynthTake {
        motion: plan.motion.clone(),
        audio: plan.audio.clone(),
        fps: plan.corpus.fps(),
        frames: poses.len(),
        audio_rate_hz: plan.rate_hz,
        audio_channels: plan.channels,
        mirror_of: None,
    })
}

/// Writes the synthetic BEAT, Trinity and ZEGGS corpora under
/// The header of ZEGGS's `info.csv`.
const ZEGGS_INFO_COLUMNS: &str = "audio_filename,audio_start_time,audio_end_time,audio_duration,\
audio_clap_time,anim_fbx_file,anim_start_time,anim_end_time,anim_duration,anim_clap_time,style,\
capture_session,acting_start_time,acting_end_time,anim_bvh,validation";

/// `out/{beat,trinity,zeggs}/` in their native release layouts (see the
/// module docs) and returns what it wrote. Every file is written through a
/// temporary file and renamed into place.
///
/// Errors: [`SynthError::Minutes`] for a non-positive duration; I/O and
/// WAV writing errors naming the file.
pub fn synthesise_bvh_corpora(out: &Path, config: &SynthConfig) -> Result<SynthReport, SynthError> {
    if !(config.minutes.is_finite() && config.minutes > 0.0) {
        return Err(SynthError::Minutes(config.minutes));
    }
    // Five takes share the duration; each gets its own seed.
    let take_s = config.minutes * 60.0 / 5.0;
    let seed = |k: u64| SplitMix64::new(config.seed.wrapping_mul(0x100_0000_01B3) ^ k).next_u64();

    let beat_root = out.join("beat");
    let beat_dir = beat_root.join("beat_english_v0.2.1");
    let trinity_root = out.join("trinity");
    let genea = trinity_root.join("GENEA_Challenge_2020_data_release/Training_data");
    let zeggs_root = out.join("zeggs");
    let clean = zeggs_root.join("clean");

    let beat_takes = [
        ("1", "1_wayne_0_1_1", SampleFormat::Pcm16, Some(LIST_INFO)),
        ("2", "2_scott_0_2_2", SampleFormat::Float32, None),
    ];
    let mut beat = Vec::new();
    for (k, (speaker, stem, format, list)) in beat_takes.into_iter().enumerate() {
        let plan = Plan {
            corpus: BvhCorpus::Beat,
            motion: beat_dir.join(speaker).join(format!("{stem}.bvh")),
            audio: beat_dir.join(speaker).join(format!("{stem}.wav")),
            duration_s: take_s,
            rate_hz: 16_000,
            channels: 1,
            format,
            list,
            frames_as_float: k == 1,
        };
        let (poses, audio) =
            synthesise_take(plan.corpus, plan.duration_s, plan.rate_hz, seed(k as u64));
        beat.push(write_take(&plan, &poses, &audio)?);
    }

    // The corrupt take: a short BEAT file cut off inside a data line.
    let corrupt_bvh = beat_dir.join("2/2_scott_0_3_3.bvh");
    let (poses, audio) = synthesise_take(BvhCorpus::Beat, 3.0, 16_000, seed(10));
    let text = Skeleton::new(BvhCorpus::Beat).file_text(&poses);
    let data_start = text.find("Frame Time:").expect("header written");
    let middle = data_start + (text.len() - data_start) / 2;
    let cut = middle + text[middle..].find(' ').expect("a data line has spaces");
    bvh::write_text_atomic(&corrupt_bvh, &text.as_bytes()[..cut])?;
    wav::write_wav(
        &corrupt_bvh.with_extension("wav"),
        16_000,
        1,
        SampleFormat::Pcm16,
        &audio,
        None,
    )?;
    let corrupt = vec![CorruptFile {
        corpus: "beat".into(),
        path: corrupt_bvh,
        what: "truncated inside a data line (a short last line; `Frames:` overstates the data)"
            .into(),
    }];

    let mut trinity = Vec::new();
    for k in 0..2u64 {
        let name = format!("Recording_{:03}", k + 1);
        let plan = Plan {
            corpus: BvhCorpus::Trinity,
            motion: genea.join("Motion").join(format!("{name}.bvh")),
            audio: genea.join("Audio").join(format!("{name}.wav")),
            duration_s: take_s,
            rate_hz: 48_000,
            channels: 2,
            format: SampleFormat::Pcm16,
            list: (k == 0).then_some(LIST_INFO),
            frames_as_float: false,
        };
        let (poses, audio) =
            synthesise_take(plan.corpus, plan.duration_s, plan.rate_hz, seed(20 + k));
        trinity.push(write_take(&plan, &poses, &audio)?);
    }

    let mut zeggs = Vec::new();
    let plan = Plan {
        corpus: BvhCorpus::Zeggs,
        motion: clean.join("001_Neutral_0_x_1_0.bvh"),
        audio: clean.join("001_Neutral_0_x_1_0.wav"),
        duration_s: take_s,
        rate_hz: 44_100,
        channels: 1,
        format: SampleFormat::Pcm16,
        list: Some(LIST_INFO),
        frames_as_float: false,
    };
    let (poses, audio) = synthesise_take(plan.corpus, plan.duration_s, plan.rate_hz, seed(30));
    let original = write_take(&plan, &poses, &audio)?;
    let mirrored: Vec<Pose> = poses.iter().map(Pose::mirrored).collect();
    let mirror_plan = Plan {
        motion: clean.join("001_Neutral_0_mirror_x_1_0.bvh"),
        audio: clean.join("001_Neutral_0_mirror_x_1_0.wav"),
        ..plan
    };
    let mut mirror = write_take(&mirror_plan, &mirrored, &audio)?;
    mirror.mirror_of = Some(original.motion.clone());
    zeggs.push(original);
    zeggs.push(mirror);
    // info.csv with the release's columns (§6.1): a row per take and per
    // mirror; the capture timecodes are not modelled and left empty.
    let mut info = String::from(ZEGGS_INFO_COLUMNS);
    for bvh in ["001_Neutral_0.bvh", "001_Neutral_0_mirror.bvh"] {
        info.push_str(&format!(
            "\n001_Neutral_0.wav,,,,,,,,,,Neutral,1,,,{bvh},FALSE"
        ));
    }
    info.push('\n');
    bvh::write_text_atomic(&zeggs_root.join("info.csv"), info.as_bytes())?;

    Ok(SynthReport {
        corpora: vec![
            SynthCorpus {
                corpus: "beat".into(),
                root: beat_root,
                takes: beat,
            },
            SynthCorpus {
                corpus: "trinity".into(),
                root: trinity_root,
                takes: trinity,
            },
            SynthCorpus {
                corpus: "zeggs".into(),
                root: zeggs_root,
                takes: zeggs,
            },
        ],
        corrupt,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use gestadapt_dataset::audio;
    use gestadapt_dataset::skeleton::{LEFT_WRIST, RIGHT_WRIST};
    use gestadapt_dataset::source::{self, LoadError};
    use gestadapt_dataset::spec::CorpusSpec;

    /// Every file under `dir` with its bytes, sorted by relative path.
    pub(crate) fn all_files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
        let mut out = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for entry in std::fs::read_dir(&d).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                } else {
                    let bytes = std::fs::read(&path).unwrap();
                    out.push((path.strip_prefix(dir).unwrap().to_path_buf(), bytes));
                }
            }
        }
        out.sort();
        out
    }

    /// Largest extent (metres) of a wrist's path over any axis.
    pub(crate) fn wrist_range(frames: &[gestadapt_dataset::features::Joints], joint: usize) -> f64 {
        (0..3)
            .map(|axis| {
                let values = frames.iter().map(|j| j[joint][axis]);
                let max = values.clone().fold(f64::MIN, f64::max);
                let min = values.fold(f64::MAX, f64::min);
                max - min
            })
            .fold(0.0, f64::max)
    }

    /// Seeds checked in full (30 seeds were checked once by hand: stationary
    /// share 2–17%, wrist extent 0.47–0.68 m, voiced fraction 0.28–0.55).
    const SEEDS: [u64; 2] = [0, 7];

    #[test]
    fn every_take_loads_encodes_moves_and_has_matching_audio() {
        for seed in SEEDS {
            check_every_take(seed);
        }
    }

    fn check_every_take(seed: u64) {
        let dir = tempfile::tempdir().unwrap();
        let report = synthesise_bvh_corpora(
            dir.path(),
            &SynthConfig {
                seed,
                ..SynthConfig::default()
            },
        )
        .unwrap();
        assert_eq!(report.corpora.len(), 3);
        for corpus in &report.corpora {
            let spec = CorpusSpec::find(&corpus.corpus).unwrap();
            let (mut left, mut right, mut still, mut steps) = (0f64, 0f64, 0usize, 0usize);
            for take in &corpus.takes {
                assert!(take.motion.starts_with(&corpus.root));
                let loaded = source::load(&take.motion, &spec, None).unwrap();
                assert_eq!(
                    loaded.frame_rate.effective,
                    take.fps,
                    "{}",
                    take.motion.display()
                );
                assert_eq!(loaded.source_frames, take.frames as u64);
                let k = (take.fps / 15.0).round() as usize;
                assert_eq!(loaded.frames.len(), take.frames.div_ceil(k));
                assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
                let features = loaded.features().unwrap();
                assert_eq!(features.len(), loaded.frames.len());
                let frames = loaded.recording_frames();
                left = left.max(wrist_range(&frames, LEFT_WRIST));
                right = right.max(wrist_range(&frames, RIGHT_WRIST));
                for pair in frames.windows(2) {
                    steps += 1;
                    let moved = [LEFT_WRIST, RIGHT_WRIST]
                        .iter()
                        .any(|&w| (pair[1][w] - pair[0][w]).norm() > 1e-4);
                    still += usize::from(!moved);
                }

                let wav = wav::read_wav(&take.audio).unwrap();
                assert_eq!(
                    (wav.rate_hz, wav.channels),
                    (take.audio_rate_hz, take.audio_channels)
                );
                let motion_s = take.frames as f64 / take.fps;
                assert!(
                    (wav.frames as f64 / wav.rate_hz as f64 - motion_s).abs() <= 1.0 / take.fps
                );
                let a16 = audio::load_16k(&take.audio).unwrap();
                assert!((a16.samples.len() as f64 / 16_000.0 - motion_s).abs() <= 1.0 / take.fps);
                let voiced = audio::voiced_fraction(
                    &a16.samples,
                    audio::VOICED_FRAME_MS,
                    audio::VOICED_THRESHOLD_DBFS,
                );
                assert!(voiced > 0.2 && voiced < 0.95, "voiced fraction {voiced}");
                println!(
                    "{}: {} frames at {} fps, voiced fraction {voiced:.2}",
                    take.motion.strip_prefix(dir.path()).unwrap().display(),
                    take.frames,
                    take.fps
                );
            }
            let share = still as f64 / steps as f64;
            println!(
                "{}: wrist range left {left:.3} m, right {right:.3} m; stationary 15 Hz steps {:.0}%",
                corpus.corpus,
                100.0 * share
            );
            assert!(left > 0.1 && right > 0.1, "both hands move: {left} {right}");
            assert!(share > 0.0 && share < 0.5, "stationary share {share}");
        }
    }

    #[test]
    fn the_corrupt_file_is_reported_and_fails_naming_itself() {
        let dir = tempfile::tempdir().unwrap();
        let report = synthesise_bvh_corpora(
            dir.path(),
            &SynthConfig {
                seed: 1,
                minutes: 0.2,
            },
        )
        .unwrap();
        assert_eq!(report.corrupt.len(), 1);
        let corrupt = &report.corrupt[0];
        let spec = CorpusSpec::find(&corrupt.corpus).unwrap();
        let err = source::load(&corrupt.path, &spec, None).unwrap_err();
        assert!(matches!(err, LoadError::Bvh(_)), "{err}");
        let message = err.to_string();
        assert!(
            message.contains(&corrupt.path.display().to_string()),
            "{message}"
        );
        assert!(message.contains("values, expected 228"), "{message}");
    }

    #[test]
    fn the_mirror_swaps_the_hands_and_shares_the_audio() {
        let dir = tempfile::tempdir().unwrap();
        let report = synthesise_bvh_corpora(
            dir.path(),
            &SynthConfig {
                seed: 2,
                minutes: 0.3,
            },
        )
        .unwrap();
        let zeggs = &report.corpora[2];
        let [original, mirror] = &zeggs.takes[..] else {
            panic!("two ZEGGS takes")
        };
        assert_eq!(mirror.mirror_of.as_ref(), Some(&original.motion));
        assert_eq!(
            std::fs::read(&original.audio).unwrap(),
            std::fs::read(&mirror.audio).unwrap()
        );
        let spec = CorpusSpec::find("zeggs").unwrap();
        let a = source::load(&original.motion, &spec, None).unwrap();
        let b = source::load(&mirror.motion, &spec, None).unwrap();
        for (fa, fb) in a.frames.iter().zip(&b.frames) {
            // Heights do not change under a left-right mirror.
            assert!((fa[LEFT_WRIST][1] - fb[RIGHT_WRIST][1]).abs() < 1e-3);
            assert!((fa[RIGHT_WRIST][1] - fb[LEFT_WRIST][1]).abs() < 1e-3);
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_bytes_and_another_seed_others() {
        let config = SynthConfig {
            seed: 42,
            minutes: 0.2,
        };
        let (a, b, c) = (
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
        );
        synthesise_bvh_corpora(a.path(), &config).unwrap();
        synthesise_bvh_corpora(b.path(), &config).unwrap();
        synthesise_bvh_corpora(c.path(), &SynthConfig { seed: 43, ..config }).unwrap();
        let (fa, fb, fc) = (
            all_files(a.path()),
            all_files(b.path()),
            all_files(c.path()),
        );
        assert_eq!(fa.len(), 15);
        assert!(fa == fb, "same seed, same bytes");
        let names = |f: &[(PathBuf, Vec<u8>)]| f.iter().map(|(p, _)| p.clone()).collect::<Vec<_>>();
        assert_eq!(names(&fa), names(&fc));
        for ((path, x), (_, y)) in fa.iter().zip(&fc) {
            // The ZEGGS take table lists names only.
            if !path.ends_with("zeggs/info.csv") {
                assert!(x != y, "{} should differ between seeds", path.display());
            }
        }
    }

    #[test]
    fn a_non_positive_duration_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let err = synthesise_bvh_corpora(
            dir.path(),
            &SynthConfig {
                seed: 0,
                minutes: 0.0,
            },
        )
        .unwrap_err();
        assert!(matches!(err, SynthError::Minutes(_)));
    }
}
