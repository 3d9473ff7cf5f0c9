//! Decimal number parsing for BVH data lines, the hot loop of every BVH corpus.
//!
//! Most BVH numbers are short decimals (`-17.402913`, `2.718282e+01`). For
//! those, a value m·10^e with m < 2^53 and |e| ≤ 22 is one correctly rounded
//! multiplication or division of two exactly representable doubles (Clinger's
//! fast path), so the result is bit-identical to `str::parse::<f64>`. Anything
//! else falls back to the standard library.

/// Powers of ten that are exact in f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Parses one ASCII number token. `None` when it is not a number; NaN and
/// infinities are returned as such (the caller decides what they mean).
pub fn parse_f64(token: &[u8]) -> Option<f64> {
    fast_path(token).or_else(|| std::str::from_utf8(token).ok()?.parse().ok())
}

fn fast_path(token: &[u8]) -> Option<f64> {
    let mut i = 0;
    let negative = match token.first() {
        Some(b'-') => {
            i = 1;
            true
        }
        Some(b'+') => {
            i = 1;
            false
        }
        _ => false,
    };
    let mut mantissa: u64 = 0;
    let mut significant = 0u32;
    let mut digits = 0u32;
    let mut exponent: i32 = 0;
    let mut push = |d: u8, mantissa: &mut u64| -> Option<()> {
        if *mantissa > 0 || d > 0 {
            significant += 1;
            if significant > 19 {
                return None;
            }
        }
        *mantissa = *mantissa * 10 + u64::from(d);
        Some(())
    };
    while let Some(d) = token.get(i).and_then(|b| digit(*b)) {
        push(d, &mut mantissa)?;
        digits += 1;
        i += 1;
    }
    if token.get(i) == Some(&b'.') {
        i += 1;
        while let Some(d) = token.get(i).and_then(|b| digit(*b)) {
            push(d, &mut mantissa)?;
            digits += 1;
            exponent -= 1;
            i += 1;
        }
    }
    if digits == 0 {
        return None;
    }
    if matches!(token.get(i), Some(b'e' | b'E')) {
        i += 1;
        let sign = match token.get(i) {
            Some(b'-') => {
                i += 1;
                -1
            }
            Some(b'+') => {
                i += 1;
                1
            }
            _ => 1,
        };
        let start = i;
        let mut e: i32 = 0;
        while let Some(d) = token.get(i).and_then(|b| digit(*b)) {
            if i - start >= 4 {
                return None;
            }
            e = e * 10 + i32::from(d);
            i += 1;
        }
        if i == start {
            return None;
        }
        exponent += sign * e;
    }
    if i != token.len() {
        return None;
    }
    let magnitude = if mantissa == 0 {
        0.0
    } else {
        if mantissa > 1 << 53 {
            return None;
        }
        let m = mantissa as f64;
        match exponent {
            0..=22 => m * POW10[exponent as usize],
            -22..=-1 => m / POW10[(-exponent) as usize],
            _ => return None,
        }
    };
    Some(if negative { -magnitude } else { magnitude })
}

fn digit(b: u8) -> Option<u8> {
    b.is_ascii_digit().then(|| b - b'0')
}

#[cfg(test)]
mod tests {
    use super::*;

    fn std_parse(s: &str) -> Option<f64> {
        s.parse().ok()
    }

    #[test]
    fn agrees_bit_for_bit_with_std_on_bvh_like_numbers() {
        let cases = [
            "0.000000",
            "-17.402913",
            "2.718282e+01",
            "-6.180340e-01",
            "0.0",
            "-0.0",
            "91.250573",
            "0.03333333333333333",
            "4211",
            "512.0",
            "+5",
            ".5",
            "5.",
            "1e22",
            "123456789012345678",
            "1234567890123456789012",
            "9007199254740993",
            "1e-300",
        ];
        for case in cases {
            let ours = parse_f64(case.as_bytes()).unwrap();
            let theirs = std_parse(case).unwrap();
            assert_eq!(ours.to_bits(), theirs.to_bits(), "{case}");
        }
    }

    #[test]
    fn seeded_random_decimals_agree_with_std() {
        // xorshift64*: a fixed seed keeps failures reproducible.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            state.wrapping_mul(0x2545_F491_4F6C_DD1D)
        };
        for _ in 0..200_000 {
            let r = next();
            let int = (r >> 40) % 100_000;
            let frac_digits = (r % 12) as usize;
            let frac = next() % 10u64.pow(frac_digits as u32).max(1);
            let sign = if r & 1 == 1 { "-" } else { "" };
            let exp = match (r >> 8) % 4 {
                0 => String::new(),
                1 => format!("e+{:02}", (r >> 16) % 30),
                2 => format!("e-{:02}", (r >> 16) % 30),
                _ => format!("E{}", (r >> 16) % 5),
            };
            let text = if frac_digits == 0 {
                format!("{sign}{int}{exp}")
            } else {
                format!("{sign}{int}.{frac:0frac_digits$}{exp}")
            };
            let ours = parse_f64(text.as_bytes()).unwrap();
            assert_eq!(
                ours.to_bits(),
                std_parse(&text).unwrap().to_bits(),
                "{text}"
            );
        }
    }

    #[test]
    fn rejects_non_numbers() {
        for case in [
            "", "-", ".", "1.2.3", "e5", "1e", "1e+", "abc", "1,5", "0x10",
        ] {
            assert_eq!(parse_f64(case.as_bytes()), None, "{case}");
        }
    }

    #[test]
    fn non_finite_values_come_back_as_such() {
        assert!(parse_f64(b"nan").unwrap().is_nan());
        assert!(parse_f64(b"-inf").unwrap().is_infinite());
        assert!(parse_f64(b"1e999").unwrap().is_infinite());
    }
}
