//! Parsers for numeric flags, so that a bad value is refused by name with what was expected: clap
//! prints "invalid value 'X' for '--flag <V>': " before each message. Flags that use them also take
//! values that look negative (`--seconds -1`), to refuse them with this message rather than clap's tip
//! about `--`.

/// A positive, finite number (durations, intervals, rates).
pub fn positive(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v <= 0.0 {
        return Err(format!("must be a positive number, got {s}"));
    }
    Ok(v)
}

/// A finite number of zero or more (tolerances).
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v < 0.0 {
        return Err(format!("must be zero or a positive number, got {s}"));
    }
    Ok(v)
}

/// [`non_negative`] as f32.
pub fn non_negative_f32(s: &str) -> Result<f32, String> {
    non_negative(s).map(|v| v as f32)
}

fn number(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("must be a number, got {s:?}"))?;
    if v.is_nan() {
        return Err(format!("must be a number, got {s}"));
    }
    if v.is_infinite() {
        return Err(format!("must be finite, got {s}"));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_numbers_are_named() {
        assert_eq!(positive("2.5"), Ok(2.5));
        assert_eq!(positive("-1").unwrap_err(), "must be a positive number, got -1");
        assert_eq!(positive("0").unwrap_err(), "must be a positive number, got 0");
        assert_eq!(positive("inf").unwrap_err(), "must be finite, got inf");
        assert_eq!(positive("NaN").unwrap_err(), "must be a number, got NaN");
        assert_eq!(positive("x").unwrap_err(), "must be a number, got \"x\"");
        assert_eq!(non_negative("0"), Ok(0.0));
        assert!(non_negative("-0.1").is_err());
    }
}
