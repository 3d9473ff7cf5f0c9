//! `gestadapt live`: real BEAT speech through stdin, paced at real time,
//! with a UDP subscriber on localhost; the same speech from a WAV onto
//! each real robot. Every command's timestamp, the joint ranges and the
//! velocity limit per tick are checked, and the gesture ticks against
//! `sample` followed by `retarget` on the same seed and box: they must be
//! the same numbers, bit for bit (same windows, same QP).

use std::io::Write;
use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gestadapt_formats::wav::{self, SampleFormat};
use serde_json::Value;

use crate::common::{gestadapt, json, s, shared};
use crate::learning::sample::model;

const SPEECH: &str = "samples/beat/2_scott_0_1_1.wav";
const BOX: &str = "--workspace=-0.3,0.3,-0.6,0.0,0.2,0.6";
/// DDIM 5 of the 300-update test model, whose clean estimates leave the
/// default divergence bound (see `sample.rs`): the mechanics are tested.
const SAMPLING: [&str; 6] = [
    "--sampler",
    "ddim",
    "--steps",
    "5",
    "--divergence-bound",
    "1e9",
];
const RATE: f64 = 50.0;

/// The first `seconds` of the BEAT speech as a 16 kHz PCM16 WAV, and its
/// samples as raw PCM16 bytes.
fn speech(test: &str, dir: &Path, seconds: f64) -> Option<(std::path::PathBuf, Vec<u8>)> {
    let path = shared(test, SPEECH)?;
    let audio = gestadapt_dataset::audio::load_16k(&path).unwrap();
    let samples = &audio.samples[..(seconds * 16_000.0) as usize];
    let wav_path = dir.join("speech.wav");
    wav::write_wav(&wav_path, 16_000, 1, SampleFormat::Pcm16, samples, None).unwrap();
    let bytes = wav::to_i16(samples)
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    Some((wav_path, bytes))
}

/// `sample` then `retarget` at the live rate: the trajectory's rows.
fn offline(wav: &Path, dir: &Path, robot: &str, urdf: Option<&Path>) -> Vec<Vec<f64>> {
    let sampled = dir.join(format!("sample-{robot}"));
    let mut args = vec![
        "sample",
        "--checkpoint",
        s(model()),
        "--audio",
        s(wav),
        BOX,
        "--out",
        s(&sampled),
        "--json",
    ];
    args.extend(SAMPLING);
    json(&gestadapt(&args));
    let retargeted = dir.join(format!("retarget-{robot}"));
    let rate = RATE.to_string();
    let mut args = vec![
        "retarget",
        "--robot",
        robot,
        "--motion",
        "",
        "--rate",
        &rate,
        "--out",
        s(&retargeted),
        "--json",
    ];
    let motion = sampled.join("motion.parquet");
    args[4] = s(&motion);
    if let Some(urdf) = urdf {
        args.extend(["--urdf", s(urdf)]);
    }
    json(&gestadapt(&args));
    let text = std::fs::read_to_string(retargeted.join("trajectory.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// The messages of a stream's lines. Each tick's `q` is also read by the
/// standard library's correctly rounded parser into `q_exact` (serde_json's
/// default float parsing may miss the last bit, and the comparison with
/// `retarget` is exact).
fn messages(text: &str) -> Vec<Value> {
    text.lines()
        .map(|line| {
            let mut message: Value = serde_json::from_str(line).unwrap();
            if let Some(at) = line.find("\"q\":[") {
                let rest = &line[at + 5..];
                let list = &rest[..rest.find(']').unwrap()];
                let exact: Vec<f64> = list.split(',').map(|v| v.parse().unwrap()).collect();
                message["q_exact"] = serde_json::json!(exact);
            }
            message
        })
        .collect()
}

/// The joints' ranges and velocity limits, from `retarget --print-config`.
fn limits(robot: &str, urdf: Option<&Path>) -> Vec<(f64, f64, f64)> {
    let mut args = vec!["retarget", "--robot", robot, "--print-config"];
    if let Some(urdf) = urdf {
        args.extend(["--urdf", s(urdf)]);
    }
    json(&gestadapt(&args))["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            let f = |k: &str| j[k].as_f64().unwrap();
            (f("lower"), f("upper"), f("velocity_limit"))
        })
        .collect()
}

/// Checks a command stream (its messages in order): start, then ticks
/// numbered from 0 at (tick − blend-in)/rate seconds, blend in, gesture,
/// blend out, from neutral back to it, within the ranges and the velocity
/// limits at every tick; then the end. Returns the gesture ticks' poses and
/// the summary.
fn check_stream(messages: &[Value], limits: &[(f64, f64, f64)]) -> (Vec<Vec<f64>>, Value) {
    let start = &messages[0];
    assert_eq!(start["type"], "start");
    assert_eq!(start["joints"].as_array().unwrap().len(), limits.len());
    assert_eq!(start["rate_hz"], RATE);
    let blend_in = start["blend_in_ticks"].as_u64().unwrap() as usize;
    let end = messages.last().unwrap();
    assert_eq!(end["type"], "end");
    let ticks = &messages[1..messages.len() - 1];
    let mut gesture = Vec::new();
    let mut last: Option<Vec<f64>> = None;
    let mut phase_order = Vec::new();
    for (i, tick) in ticks.iter().enumerate() {
        assert_eq!(tick["type"], "tick");
        assert_eq!(tick["tick"], i);
        let t = tick["t"].as_f64().unwrap();
        // To the last bits serde_json's parser may miss.
        let due = (i as f64 - blend_in as f64) / RATE;
        assert!((t - due).abs() < 1e-12, "tick {i} at {t} s, due at {due} s");
        let q: Vec<f64> = tick["q_exact"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for (j, &(lower, upper, velocity)) in limits.iter().enumerate() {
            assert!(
                q[j] >= lower - 1e-9 && q[j] <= upper + 1e-9,
                "tick {i} joint {j}: {} outside [{lower}, {upper}]",
                q[j]
            );
            if let Some(last) = &last {
                let step = (q[j] - last[j]).abs();
                assert!(
                    step <= velocity / RATE + 1e-9,
                    "tick {i} joint {j}: {step} rad in one tick, limit {}",
                    velocity / RATE
                );
            }
        }
        let phase = tick["phase"].as_str().unwrap().to_string();
        if phase_order.last() != Some(&phase) {
            phase_order.push(phase.clone());
        }
        if phase == "gesture" {
            gesture.push(q.clone());
        }
        last = Some(q);
    }
    assert_eq!(phase_order, ["blend_in", "gesture", "blend_out"]);
    assert_eq!(
        ticks.iter().filter(|t| t["phase"] == "blend_in").count(),
        blend_in
    );
    let summary = end["summary"].clone();
    assert_eq!(summary["ticks"], ticks.len());
    assert_eq!(summary["range_violations"], 0);
    assert_eq!(summary["velocity_violations"], 0);
    (gesture, summary)
}

/// The gesture ticks are `retarget`'s rows after `sample`, exactly.
fn assert_same_as_offline(gesture: &[Vec<f64>], offline: &[Vec<f64>]) {
    assert_eq!(gesture.len(), offline.len());
    for (k, (live, row)) in gesture.iter().zip(offline).enumerate() {
        assert!(
            (row[0] - k as f64 / RATE).abs() < 1e-12,
            "row {k} at {} s",
            row[0]
        );
        assert_eq!(live[..], row[1..], "tick {k}");
    }
}

/// `live` from a WAV (virtual clock) onto `robot` with `extra` arguments:
/// its stream, checked by [`check_stream`], and the stream's messages.
fn live_from_wav(
    wav: &Path,
    robot: &str,
    urdf: Option<&Path>,
    extra: &[&str],
) -> (Vec<Value>, Vec<Vec<f64>>, Value) {
    let rate = RATE.to_string();
    let mut args = vec![
        "live",
        "--checkpoint",
        s(model()),
        "--robot",
        robot,
        "--audio",
        s(wav),
        BOX,
        "--rate",
        &rate,
        "--out",
        "-",
    ];
    if let Some(urdf) = urdf {
        args.extend(["--urdf", s(urdf)]);
    }
    args.extend(SAMPLING);
    args.extend(extra);
    let output = gestadapt(&args);
    assert!(
        output.status.success(),
        "{robot}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let lines = messages(&String::from_utf8(output.stdout).unwrap());
    let (gesture, summary) = check_stream(&lines, &limits(robot, urdf));
    (lines, gesture, summary)
}

#[test]
fn live_from_stdin_reaches_a_udp_subscriber_as_sample_and_retarget_would() {
    let test = "live_from_stdin_reaches_a_udp_subscriber_as_sample_and_retarget_would";
    let dir = tempfile::tempdir().unwrap();
    let Some((wav_path, pcm)) = speech(test, dir.path(), 4.5) else {
        return;
    };
    // A free port for the publisher.
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let publisher = format!("127.0.0.1:{port}");
    let subscriber = UdpSocket::bind("127.0.0.1:0").unwrap();
    subscriber
        .set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gestadapt"))
        .args([
            "live",
            "--checkpoint",
            s(model()),
            "--robot",
            "demo",
            "--stdin",
            BOX,
        ])
        .args(SAMPLING)
        .args([
            "--rate",
            &RATE.to_string(),
            "--publish",
            &publisher,
            "--out",
            "-",
        ])
        // Two seconds of slack per window: a busy test machine must not
        // make a deadline miss (which would rightly change the commands).
        .args(["--blend", "2"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The stream is read as it comes: a full pipe would hold the commands up.
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut text).unwrap();
        text
    });
    // The speech, as a microphone delivers it: 20 ms at a time.
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || {
        let started = Instant::now();
        for (i, chunk) in pcm.chunks(640).enumerate() {
            let due = Duration::from_millis(20 * i as u64);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
            stdin.write_all(chunk).unwrap();
        }
    });
    // Subscribe until the publisher answers (it binds before loading the
    // model, long before its first message, 2 s of speech later).
    let mut datagrams: Vec<Value> = Vec::new();
    let mut buffer = vec![0u8; 65_536];
    let subscribed = Instant::now();
    while datagrams.is_empty() {
        assert!(
            subscribed.elapsed() < Duration::from_secs(60),
            "no answer from {publisher}"
        );
        subscriber.send_to(b"subscribe", &publisher).unwrap();
        if let Ok((n, _)) = subscriber.recv_from(&mut buffer) {
            datagrams.push(serde_json::from_slice(&buffer[..n]).unwrap());
        }
    }
    subscriber
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    while datagrams.last().unwrap()["type"] != "end" {
        let (n, _) = subscriber.recv_from(&mut buffer).unwrap();
        datagrams.push(serde_json::from_slice(&buffer[..n]).unwrap());
    }
    writer.join().unwrap();
    let stdout = reader.join().unwrap();
    let output = child.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let lines = messages(&stdout);
    // The subscriber got every message of stdout, the end cut to its counts.
    assert_eq!(datagrams.len(), lines.len());
    for (datagram, line) in datagrams.iter().zip(&lines[..lines.len() - 1]) {
        let mut line = line.clone();
        if let Some(object) = line.as_object_mut() {
            object.remove("q_exact");
        }
        assert_eq!(*datagram, line);
    }
    let (gesture, summary) = check_stream(&lines, &limits("demo", None));
    assert_eq!(
        datagrams.last().unwrap()["summary"]["ticks"],
        summary["ticks"]
    );
    assert_eq!(summary["clock"], "wall");
    assert_eq!(summary["held_ticks"], 0, "{summary:#}");
    // 4.5 s: 68 frames in 3 windows; 50 Hz ticks up to the last frame.
    assert_eq!(summary["frames"], 68);
    assert_eq!(summary["windows"], 3);
    assert_eq!(summary["gesture_ticks"], 224);
    // Each window came after its speech, and was retargeted after it came.
    for window in summary["per_window"].as_array().unwrap() {
        let f = |k: &str| window[k].as_f64().unwrap();
        assert!(f("generated_s") >= f("audio_available_s"));
        assert!(f("first_tick_retargeted_s") >= f("generated_s"));
        assert!(f("first_tick_emitted_s") >= f("first_tick_retargeted_s"));
    }
    // Window 1 hears speech up to 4 s (frame 60); paced at real time, that
    // is not known before 4 s.
    let second = &summary["per_window"][1];
    assert!(
        second["audio_available_s"].as_f64().unwrap() >= 3.9,
        "{second}"
    );
    assert_same_as_offline(&gesture, &offline(&wav_path, dir.path(), "demo", None));
}

#[test]
fn live_from_a_wav_onto_each_real_robot_matches_sample_and_retarget() {
    let test = "live_from_a_wav_onto_each_real_robot_matches_sample_and_retarget";
    let dir = tempfile::tempdir().unwrap();
    let Some((wav_path, _)) = speech(test, dir.path(), 3.0) else {
        return;
    };
    for (robot, relative) in crate::robots::retarget::ROBOTS {
        let Some(urdf) = shared(test, relative) else {
            return;
        };
        let (lines, gesture, summary) = live_from_wav(&wav_path, robot, Some(&urdf), &[]);
        assert_eq!(summary["clock"], "virtual");
        assert_eq!(summary["held_ticks"], 0);
        assert_eq!(lines[0]["t0_unix_s"], Value::Null);
        assert_same_as_offline(
            &gesture,
            &offline(&wav_path, dir.path(), robot, Some(&urdf)),
        );
    }
}

#[test]
fn listening_with_a_lookahead_hears_less_of_each_window() {
    let test = "listening_with_a_lookahead_hears_less_of_each_window";
    let dir = tempfile::tempdir().unwrap();
    let Some((wav_path, _)) = speech(test, dir.path(), 4.5) else {
        return;
    };
    let run = |lookahead: &str| {
        let (_, gesture, summary) =
            live_from_wav(&wav_path, "demo", None, &["--lookahead", lookahead]);
        (gesture, summary)
    };
    let offline = offline(&wav_path, dir.path(), "demo", None);
    // A window hears 4 history frames and 2 s of its own: 3 s ahead is all of it.
    let (all, summary) = run("3");
    assert_eq!(summary["lookahead_s"], 3.0);
    assert_same_as_offline(&all, &offline);
    // Half a second ahead: silence for the rest of each window, other motion,
    // as many ticks, all within the limits (`check_stream`).
    let (half, _) = run("0.5");
    assert_eq!(half.len(), offline.len());
    let differ = half
        .iter()
        .zip(&offline)
        .filter(|(a, b)| a[..] != b[1..])
        .count();
    assert!(
        differ > half.len() / 2,
        "{differ} of {} ticks differ",
        half.len()
    );
}
