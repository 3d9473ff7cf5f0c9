//! `cargo bench --bench live [-- SECONDS] [PRESET ...]`: the latency budget
//! of `gestadapt live` on this CPU, for the `tiny` and `paper` presets
//! (untrained weights: the time does not depend on them) at DDIM 5, 10
//! and 20 with the paper's guidance (G = 96), onto Unitree G1 at 50 Hz.
//!
//! Each run is the real thing: the BEAT speech sample played at real time
//! (10 ms at a time, as a microphone delivers it), windows generated as
//! their speech arrives, each command emitted at its playback time. Per
//! run: the first window's stages (its speech known → generated → first
//! tick retargeted → first command out), the time to the first command,
//! generation per window and the sustained real-time factor, the QP per
//! tick, and the deadline misses. `paper` at DDIM 10 plays SECONDS of
//! speech (default 60); the others 20 s. Targets (issue 24): first command
//! under 250 ms with `tiny` and under 1 s with `paper`; no miss over 60 s
//! with `paper` at DDIM 10.
//!
//! Needs `../shared` (or `$GESTADAPT_SHARED`) for the speech and the robot.
//! Threads: `RAYON_NUM_THREADS` (default: all cores).

use std::path::PathBuf;

use candle_core::Device;
use gestadapt_dataset::audio::DATASET_RATE_HZ;
use gestadapt_learning::model::config::Config;
use gestadapt_learning::sample::sampler::{Method, Sampler, Settings};
use gestadapt_learning::sample::Workspaces;
use gestadapt_live::speech::{self, Speech};
use gestadapt_live::{Clock, Plan, Summary};
use gestadapt_robots::profile::RawProfile;
use gestadapt_robots::workspace::NormalisedBox;

const SPEECH: &str = "samples/beat/2_scott_0_3_3.wav";
const G1: &str = "robots/unitree_g1/g1_29dof_rev_1_0.urdf";
const BOX: [f64; 6] = [-0.3, 0.3, -0.6, 0.0, 0.2, 0.6];
const RATE_HZ: f64 = 50.0;

fn main() {
    // One pool for the products and the kernels, as the CLI runs them.
    gestadapt_learning::threads::configure(None).expect("threads");
    let mut args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let long_s = match args.first().and_then(|a| a.parse::<f64>().ok()) {
        Some(s) => {
            args.remove(0);
            s
        }
        None => 60.0,
    };
    let presets = if args.is_empty() {
        vec!["tiny".to_string(), "paper".to_string()]
    } else {
        args
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let shared = std::env::var_os("GESTADAPT_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared"));
    if !shared.join(SPEECH).exists() || !shared.join(G1).exists() {
        eprintln!(
            "live bench: {} or {} is absent; nothing to measure",
            SPEECH, G1
        );
        return;
    }
    let audio =
        gestadapt_dataset::audio::load_16k(&shared.join(SPEECH)).expect("the BEAT speech reads");
    let (raw, path) = RawProfile::find("g1").unwrap();
    let profile = raw.resolve(&path, &shared.join(G1), None).unwrap();
    println!(
        "live bench: BEAT speech paced at real time, G1 at {RATE_HZ} Hz, G = 96, {} threads ({})",
        rayon::current_num_threads(),
        env!("CARGO_PKG_VERSION")
    );
    println!(
        "\n| preset | DDIM | speech s | speech → generated ms | → retargeted ms | → first command ms | \
         first command ms | playback delay ms | generate ms mean / max | RTF | QP µs/tick mean / max | \
         held ticks | late windows | limit violations |"
    );
    println!("|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|");
    for preset in &presets {
        let config = Config::preset(preset).unwrap();
        let sampler = Sampler::untrained(&config, 0, &Device::Cpu).unwrap();
        for steps in [5, 10, 20] {
            let seconds = if preset == "paper" && steps == 10 {
                long_s
            } else {
                20.0
            };
            let samples =
                ((seconds * f64::from(DATASET_RATE_HZ)) as usize).min(audio.samples.len());
            let plan = Plan {
                profile: &profile,
                sampler: &sampler,
                representation: config.model.representation,
                settings: Settings {
                    method: Method::Ddim { steps },
                    // Untrained weights leave the data's range: time them anyway.
                    divergence_bound: 1e9,
                    ..Settings::paper(config.diffusion.steps)
                },
                history: None,
                workspaces: Workspaces::All(NormalisedBox::new(BOX).unwrap()),
                seed: 0,
                rate_hz: RATE_HZ,
                lookahead_s: None,
                clock: Clock::Wall,
                blend_s: gestadapt_live::DEFAULT_BLEND_S,
            };
            let speech = Speech::new();
            speech::feed_paced(speech.clone(), audio.samples[..samples].to_vec());
            let summary =
                gestadapt_live::run(&plan, &speech, &mut |_| Ok(())).expect("the run ends");
            row(preset, steps, &summary);
        }
    }
}

fn row(preset: &str, steps: usize, s: &Summary) {
    let first = &s.per_window[0];
    let ms = |v: f64| format!("{:.0}", v * 1e3);
    let first_command = s.time_to_first_command_s.unwrap_or(f64::NAN);
    let retargeted = first.first_tick_retargeted_s.unwrap_or(f64::NAN);
    println!(
        "| {preset} | {steps} | {:.0} | {} | {} | {} | {} | {} | {} / {} | {:.3} | {:.0} / {:.0} | {} | {} | {} |",
        s.speech_s,
        ms(first.generate_s),
        ms(retargeted - first.generated_s),
        ms(first.audio_available_s + first_command - retargeted),
        ms(first_command),
        ms(s.playback_delay_s.unwrap_or(f64::NAN)),
        ms(s.generate_s_mean),
        ms(s.generate_s_max),
        s.real_time_factor,
        s.retarget_us_mean,
        s.retarget_us_max,
        s.held_ticks,
        s.late_windows,
        s.range_violations + s.velocity_violations,
    );
    if let Some(error) = &s.error {
        println!("  ({preset}, DDIM {steps}: {error})");
    }
}
