//! WAV against scipy's `scipy.io.wavfile`: each side reads what the other
//! writes, sample for sample. Integer samples and float bit patterns are
//! compared exactly: both sides store the same bits or the test fails.

use gestadapt_formats::wav::{read_wav, write_wav, SampleFormat};
use gestadapt_testkit::{python, python_has};

const LIST: &[(&str, &str)] = &[("ISFT", "Lavf58.76.100"), ("INAM", "take 1")];

/// `frames` frames of two tones (stereo: a different pair per channel),
/// peak below 0.9.
fn tones(rate_hz: u32, frames: usize, channels: u16) -> Vec<f32> {
    let tau = std::f64::consts::TAU;
    (0..frames)
        .flat_map(|i| {
            let t = i as f64 / rate_hz as f64;
            (0..channels).map(move |c| {
                let c = c as f64;
                (0.5 * (tau * (220.0 + 100.0 * c) * t).sin()
                    + 0.35 * (tau * (1000.0 + 333.0 * c) * t + 0.3).sin()) as f32
            })
        })
        .collect()
}

#[test]
fn scipy_reads_what_we_write_and_we_read_what_scipy_writes() {
    let test = "scipy_reads_what_we_write_and_we_read_what_scipy_writes";
    if !python_has(test, &["numpy"]) || !python_has(test, &["scipy.io.wavfile"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ours_pcm24 = dir.path().join("ours_pcm24.wav");
    let ours_float = dir.path().join("ours_float.wav");
    let theirs_float = dir.path().join("theirs_float.wav");
    let theirs_pcm16 = dir.path().join("theirs_pcm16.wav");
    let stereo = tones(22_050, 301, 2);
    let mono = tones(16_000, 301, 1);
    write_wav(
        &ours_pcm24,
        22_050,
        2,
        SampleFormat::Pcm24,
        &stereo,
        Some(LIST),
    )
    .unwrap();
    write_wav(
        &ours_float,
        16_000,
        1,
        SampleFormat::Float32,
        &mono,
        Some(LIST),
    )
    .unwrap();

    // scipy returns 24-bit PCM left-justified in int32.
    let code = r#"
import json, sys
import numpy as np
from scipy.io import wavfile
out = {}
for key, name in (("pcm24", sys.argv[1]), ("float", sys.argv[2])):
    rate, x = wavfile.read(name)
    # Exact integers: 24-bit values, or float32 bit patterns.
    values = x >> 8 if x.dtype == np.int32 else x.view(np.uint32)
    out[key] = {"rate": int(rate), "dtype": x.dtype.name, "shape": list(x.shape),
                "values": values.reshape(-1).tolist()}
t = np.arange(300) / 22050
stereo = np.stack([0.5 * np.sin(2 * np.pi * 440 * t), 0.3 * np.cos(2 * np.pi * 700 * t)], axis=1)
wavfile.write(sys.argv[3], 22050, stereo.astype(np.float32))
wavfile.write(sys.argv[4], 22050, np.round(stereo * 32767).astype(np.int16))
out["theirs_float"] = stereo.astype(np.float32).view(np.uint32).reshape(-1).tolist()
out["theirs_pcm16"] = np.round(stereo * 32767).astype(np.int16).reshape(-1).tolist()
print(json.dumps(out))
"#;
    let printed = python(
        code,
        &[&ours_pcm24, &ours_float, &theirs_float, &theirs_pcm16],
    );
    let json: serde_json::Value = serde_json::from_str(&printed).unwrap();
    let integers = |v: &serde_json::Value| -> Vec<i64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_i64().unwrap())
            .collect()
    };
    let bits_to_f32 = |v: &serde_json::Value| -> Vec<f32> {
        integers(v)
            .into_iter()
            .map(|b| f32::from_bits(b as u32))
            .collect()
    };

    assert_eq!(json["pcm24"]["rate"], 22_050);
    assert_eq!(json["pcm24"]["shape"], serde_json::json!([301, 2]));
    // What the writer stores: x·2^23 rounded half away from zero (no
    // sample here reaches full scale, so nothing clamps).
    let expected: Vec<i64> = stereo
        .iter()
        .map(|&x| (x as f64 * 8_388_608.0).round() as i64)
        .collect();
    assert_eq!(integers(&json["pcm24"]["values"]), expected);
    assert_eq!(json["float"]["rate"], 16_000);
    assert_eq!(json["float"]["dtype"], "float32");
    assert_eq!(json["float"]["shape"], serde_json::json!([301]));
    assert_eq!(bits_to_f32(&json["float"]["values"]), mono);

    // scipy writes float with an 18-byte fmt chunk and a fact chunk.
    let wav = read_wav(&theirs_float).unwrap();
    assert_eq!(
        (wav.rate_hz, wav.channels, wav.format, wav.frames),
        (22_050, 2, SampleFormat::Float32, 300)
    );
    let theirs = bits_to_f32(&json["theirs_float"]);
    let mean: Vec<f32> = theirs.chunks(2).map(|f| (f[0] + f[1]) / 2.0).collect();
    assert_eq!(wav.mono, mean);
    let wav = read_wav(&theirs_pcm16).unwrap();
    assert_eq!(
        (wav.channels, wav.format, wav.frames),
        (2, SampleFormat::Pcm16, 300)
    );
    let theirs = integers(&json["theirs_pcm16"]);
    let mean: Vec<f32> = theirs
        .chunks(2)
        .map(|f| (f[0] as f32 / 32_768.0 + f[1] as f32 / 32_768.0) / 2.0)
        .collect();
    assert_eq!(wav.mono, mean);
}
