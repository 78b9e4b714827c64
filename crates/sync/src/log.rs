//! Device logs: `device_time,arrival_time` pairs recorded from a real device, read in any units
//! and stamped with a clock estimator, so users can correct their own recordings
//! (`syncscan sync estimate`).
//!
//! Input: one pair per line, comma-separated; blank lines and lines starting with `#` are skipped;
//! a first line starting with a letter is a header. Values are decimals (`12.5`, `-3`, `1.5e-3`)
//! in the stated [`TimeUnit`]; tick counts (`ticks:HZ`) are non-negative integers. Every error
//! names the file and the line.
//!
//! Output: `device_time,arrival_time,global_stamp_ns`, the first two as they were written.

use crate::clock::{TickRate, Unwrapper};
use crate::error::{ConfigError, LogError, LogLineError, UnitError};
use crate::estimate::{ClockEstimator, Method};
use crate::stamp::ClockStamper;
use std::fmt;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use syncscan_core::Stamp;

/// The unit of a column of times.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum TimeUnit {
    /// Seconds (`s`).
    Seconds,
    /// Milliseconds (`ms`).
    Millis,
    /// Microseconds (`us`).
    Micros,
    /// Nanoseconds (`ns`).
    Nanos,
    /// Integer ticks of a counter at the given rate (`ticks:HZ`).
    Ticks(TickRate),
}

impl FromStr for TimeUnit {
    type Err = UnitError;
    fn from_str(s: &str) -> Result<TimeUnit, UnitError> {
        match s {
            "s" => Ok(TimeUnit::Seconds),
            "ms" => Ok(TimeUnit::Millis),
            "us" | "µs" => Ok(TimeUnit::Micros),
            "ns" => Ok(TimeUnit::Nanos),
            _ => match s.strip_prefix("ticks:") {
                Some(hz) => TickRate::parse(hz).map(TimeUnit::Ticks),
                None => Err(UnitError { text: s.to_string() }),
            },
        }
    }
}

impl fmt::Display for TimeUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TimeUnit::Seconds => f.write_str("s"),
            TimeUnit::Millis => f.write_str("ms"),
            TimeUnit::Micros => f.write_str("us"),
            TimeUnit::Nanos => f.write_str("ns"),
            TimeUnit::Ticks(r) => write!(f, "ticks:{}", r.as_hz()),
        }
    }
}

/// Why a single value could not be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ValueError {
    NotANumber,
    Fraction,
    Negative,
    Overflow,
}

/// A value as read: nanoseconds, or raw ticks.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum TimeValue {
    /// Nanoseconds.
    Nanos(i64),
    /// Raw ticks of a counter.
    Ticks(u64),
}

/// Parses a decimal `[-]digits[.digits][e[-]digits]` scaled by `scale` ns per unit, rounding to
/// the nearest nanosecond.
fn parse_decimal_ns(text: &str, scale: i128) -> Result<i64, ValueError> {
    let (mantissa, exp) = match text.find(['e', 'E']) {
        Some(i) => (
            &text[..i],
            text[i + 1..].parse::<i32>().map_err(|_| ValueError::NotANumber)?,
        ),
        None => (text, 0),
    };
    let (neg, digits) = match mantissa.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, mantissa.strip_prefix('+').unwrap_or(mantissa)),
    };
    let (int, frac) = digits.split_once('.').unwrap_or((digits, ""));
    if int.is_empty() && frac.is_empty()
        || !int.bytes().all(|b| b.is_ascii_digit())
        || !frac.bytes().all(|b| b.is_ascii_digit())
    {
        return Err(ValueError::NotANumber);
    }
    let all = format!("{int}{frac}");
    let all = all.trim_start_matches('0');
    if all.len() > 36 {
        return Err(ValueError::Overflow);
    }
    let m: i128 = if all.is_empty() {
        0
    } else {
        all.parse().map_err(|_| ValueError::Overflow)?
    };
    let e = exp as i64 - frac.len() as i64;
    let v = m.checked_mul(scale).ok_or(ValueError::Overflow)?;
    let v = if e >= 0 {
        let p = 10i128
            .checked_pow(u32::try_from(e).map_err(|_| ValueError::Overflow)?)
            .ok_or(ValueError::Overflow)?;
        v.checked_mul(p).ok_or(ValueError::Overflow)?
    } else if -e > 38 {
        0
    } else {
        let p = 10i128.pow((-e) as u32);
        (v + p / 2) / p
    };
    let v = if neg { -v } else { v };
    i64::try_from(v).map_err(|_| ValueError::Overflow)
}

impl TimeUnit {
    fn parse_value(&self, text: &str) -> Result<TimeValue, ValueError> {
        let scale = match self {
            TimeUnit::Seconds => 1_000_000_000,
            TimeUnit::Millis => 1_000_000,
            TimeUnit::Micros => 1_000,
            TimeUnit::Nanos => 1,
            TimeUnit::Ticks(_) => {
                if text.starts_with('-') {
                    return Err(ValueError::Negative);
                }
                return match text.parse::<u64>() {
                    Ok(t) => Ok(TimeValue::Ticks(t)),
                    Err(_) if parse_decimal_ns(text, 1).is_ok() => Err(ValueError::Fraction),
                    Err(_) if text.bytes().all(|b| b.is_ascii_digit()) && !text.is_empty() => Err(ValueError::Overflow),
                    Err(_) => Err(ValueError::NotANumber),
                };
            }
        };
        parse_decimal_ns(text, scale).map(TimeValue::Nanos)
    }

    /// Nanoseconds of a value in this unit (ticks converted without unwrapping).
    pub fn to_ns(&self, v: TimeValue) -> Option<i64> {
        match (self, v) {
            (_, TimeValue::Nanos(ns)) => Some(ns),
            (TimeUnit::Ticks(r), TimeValue::Ticks(t)) => r.ticks_to_ns(t as i128),
            (_, TimeValue::Ticks(t)) => i64::try_from(t).ok(),
        }
    }
}

/// How to read and stamp a log.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct LogOptions {
    /// Unit of `device_time`.
    pub device_unit: TimeUnit,
    /// Unit of `arrival_time`.
    pub arrival_unit: TimeUnit,
    /// The estimator.
    pub method: Method,
    /// The path's constant latency, subtracted from arrivals, ns.
    pub latency_ns: i64,
    /// Width of the device's tick counter if it wraps (only with a `ticks:HZ` device unit).
    pub device_wrap_bits: Option<u32>,
}

impl Default for LogOptions {
    /// Seconds for both columns, the hull estimator, no latency, no wrapping.
    fn default() -> LogOptions {
        LogOptions {
            device_unit: TimeUnit::Seconds,
            arrival_unit: TimeUnit::Seconds,
            method: Method::Hull,
            latency_ns: 0,
            device_wrap_bits: None,
        }
    }
}

impl LogOptions {
    /// Checks that the options fit together.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Some(bits) = self.device_wrap_bits {
            if !matches!(self.device_unit, TimeUnit::Ticks(_)) {
                return Err(ConfigError::OutOfRange {
                    name: "device wrap bits",
                    value: bits.to_string(),
                    expected: "only with a ticks:HZ device unit",
                });
            }
            Unwrapper::new(bits)?;
        }
        Ok(())
    }
}

/// One row of a log.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogRow {
    /// 1-based line number in the file.
    pub line: usize,
    /// `device_time` as written.
    pub device_text: String,
    /// `arrival_time` as written.
    pub arrival_text: String,
    /// The device time.
    pub device: TimeValue,
    /// The arrival time.
    pub arrival: Stamp,
}

fn line_error(path: &Path, line: usize, error: LogLineError) -> LogError {
    LogError::Line {
        path: path.to_path_buf(),
        line,
        error,
    }
}

/// Reads a log from `reader`; `path` names it in errors.
pub fn read_log<R: BufRead>(reader: R, path: &Path, opts: &LogOptions) -> Result<Vec<LogRow>, LogError> {
    let mut rows = Vec::new();
    let mut seen_content = false;
    for (i, line) in reader.lines().enumerate() {
        let lineno = i + 1;
        let line = line.map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let text = line.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let first = !seen_content;
        seen_content = true;
        if first && text.starts_with(|c: char| c.is_ascii_alphabetic()) {
            continue;
        }
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        if fields.len() != 2 {
            return Err(line_error(
                path,
                lineno,
                LogLineError::FieldCount { found: fields.len() },
            ));
        }
        let parse = |column: &'static str, unit: &TimeUnit, t: &str| -> Result<TimeValue, LogError> {
            unit.parse_value(t).map_err(|e| {
                let text = t.to_string();
                let unit_s = unit.to_string();
                let err = match e {
                    ValueError::Overflow => LogLineError::Overflow {
                        column,
                        text,
                        unit: unit_s,
                    },
                    ValueError::Fraction => LogLineError::Number {
                        column,
                        text,
                        unit: unit_s,
                        hint: " (tick counts are whole numbers)",
                    },
                    ValueError::Negative => LogLineError::Number {
                        column,
                        text,
                        unit: unit_s,
                        hint: " (tick counts are not negative)",
                    },
                    ValueError::NotANumber => LogLineError::Number {
                        column,
                        text,
                        unit: unit_s,
                        hint: "",
                    },
                };
                line_error(path, lineno, err)
            })
        };
        let device = parse("device_time", &opts.device_unit, fields[0])?;
        let arrival_v = parse("arrival_time", &opts.arrival_unit, fields[1])?;
        let arrival = opts.arrival_unit.to_ns(arrival_v).ok_or_else(|| {
            line_error(
                path,
                lineno,
                LogLineError::Overflow {
                    column: "arrival_time",
                    text: fields[1].into(),
                    unit: opts.arrival_unit.to_string(),
                },
            )
        })?;
        if opts.device_wrap_bits.is_none() && opts.device_unit.to_ns(device).is_none() {
            return Err(line_error(
                path,
                lineno,
                LogLineError::Overflow {
                    column: "device_time",
                    text: fields[0].into(),
                    unit: opts.device_unit.to_string(),
                },
            ));
        }
        rows.push(LogRow {
            line: lineno,
            device_text: fields[0].into(),
            arrival_text: fields[1].into(),
            device,
            arrival: Stamp(arrival),
        });
    }
    if rows.is_empty() {
        return Err(LogError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(rows)
}

/// The result of [`estimate_log`].
#[derive(Clone, Debug, PartialEq)]
pub struct LogEstimate {
    /// One global stamp per row.
    pub stamps: Vec<Stamp>,
    /// The device clock's drift at the end, in ppm, if the method tracks drift.
    pub drift_ppm: Option<f64>,
    /// How often the estimator restarted (device clock resets).
    pub resets: u64,
}

/// Stamps every row, in order, online (each stamp uses the rows up to it).
pub fn estimate_log(rows: &[LogRow], opts: &LogOptions) -> Result<LogEstimate, ConfigError> {
    opts.validate()?;
    let mut stamper = ClockStamper::new(opts.method.build(), opts.latency_ns);
    if let TimeUnit::Ticks(rate) = opts.device_unit {
        let unwrap = opts.device_wrap_bits.map(Unwrapper::new).transpose()?;
        stamper = stamper.with_ticks(rate, unwrap);
    }
    let stamps = rows
        .iter()
        .map(|r| match r.device {
            TimeValue::Ticks(t) => stamper.stamp_ticks(t, r.arrival),
            TimeValue::Nanos(ns) => stamper.stamp_ns(ns, r.arrival),
        })
        .collect();
    Ok(LogEstimate {
        stamps,
        drift_ppm: stamper.estimator().drift_ppm(),
        resets: stamper.resets(),
    })
}

/// Writes `device_time,arrival_time,global_stamp_ns` rows.
pub fn write_stamped<W: Write>(mut out: W, rows: &[LogRow], stamps: &[Stamp]) -> std::io::Result<()> {
    writeln!(out, "device_time,arrival_time,global_stamp_ns")?;
    for (r, s) in rows.iter().zip(stamps) {
        writeln!(out, "{},{},{}", r.device_text, r.arrival_text, s.0)?;
    }
    out.flush()
}

/// Reads the log at `path` (`-` for standard input is the caller's business: pass the reader).
pub fn read_log_file(path: &Path, opts: &LogOptions) -> Result<Vec<LogRow>, LogError> {
    let file = std::fs::File::open(path).map_err(|source| LogError::Io {
        path: PathBuf::from(path),
        source,
    })?;
    read_log(std::io::BufReader::new(file), path, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reads `input` with `opts`, stamps it, and compares the output CSV (or the error message)
    /// with `expected`.
    fn check(input: &str, opts: LogOptions, expected: &str) {
        let got = match read_log(input.as_bytes(), Path::new("in.csv"), &opts) {
            Ok(rows) => {
                let est = estimate_log(&rows, &opts).unwrap();
                let mut out = Vec::new();
                write_stamped(&mut out, &rows, &est.stamps).unwrap();
                String::from_utf8(out).unwrap()
            }
            Err(e) => e.to_string(),
        };
        assert_eq!(got.trim_end(), expected.trim_end(), "input:\n{input}");
    }

    fn units(device: &str, arrival: &str) -> LogOptions {
        LogOptions {
            device_unit: device.parse().unwrap(),
            arrival_unit: arrival.parse().unwrap(),
            ..LogOptions::default()
        }
    }

    #[test]
    fn stamps_in_any_units() {
        // Offset 100 s; the first row is 1 ms late. Its stamp can only be its arrival; the
        // second row's (clamped) slope puts its stamp after its arrival, so the arrival bounds
        // it; the third row's hull edge is flat and exact.
        check(
            "device_time,arrival_time\n0.0,100.001\n# comment\n\n1.0,101.0\n2.0,102.0\n",
            units("s", "s"),
            "device_time,arrival_time,global_stamp_ns\n0.0,100.001,100001000000\n1.0,101.0,101000000000\n2.0,102.0,102000000000",
        );
        check(
            "5000,7.5\n6000,7.501\n",
            units("us", "ms"),
            "device_time,arrival_time,global_stamp_ns\n5000,7.5,7500000\n6000,7.501,7501000",
        );
        check(
            "3312787,1e9\n6625574,2e9\n",
            units("ticks:3312787", "ns"),
            "device_time,arrival_time,global_stamp_ns\n3312787,1e9,1000000000\n6625574,2e9,2000000000",
        );
    }

    #[test]
    fn wrapping_tick_counters_are_unwrapped() {
        let opts = LogOptions {
            device_wrap_bits: Some(8),
            ..units("ticks:100", "ms")
        };
        check(
            "250,2500\n254,2540\n2,2580\n",
            opts,
            "device_time,arrival_time,global_stamp_ns\n250,2500,2500000000\n254,2540,2540000000\n2,2580,2580000000",
        );
    }

    #[test]
    fn bad_input_names_file_and_line() {
        check(
            "1,2\n3\n",
            units("s", "s"),
            "in.csv:2: expected 2 comma-separated fields `device_time,arrival_time`, found 1",
        );
        check(
            "1,2\n3,x\n",
            units("s", "s"),
            "in.csv:2: arrival_time `x` is not a number in unit `s`",
        );
        check(
            "# only\n\n",
            units("s", "s"),
            "in.csv: no `device_time,arrival_time` rows",
        );
        check(
            "1.5,2\n",
            units("ticks:1000", "s"),
            "in.csv:1: device_time `1.5` is not a number in unit `ticks:1000` (tick counts are whole numbers)",
        );
        check(
            "-1,2\n",
            units("ticks:1000", "s"),
            "in.csv:1: device_time `-1` is not a number in unit `ticks:1000` (tick counts are not negative)",
        );
        check(
            "1,99999999999\n",
            units("s", "s"),
            "in.csv:1: arrival_time `99999999999` in unit `s` overflows 64-bit nanoseconds",
        );
        check(
            "header,line\nheader,again\n",
            units("s", "s"),
            "in.csv:2: device_time `header` is not a number in unit `s`",
        );
    }

    #[test]
    fn units_parse() {
        assert_eq!("us".parse::<TimeUnit>(), Ok(TimeUnit::Micros));
        assert!("minutes".parse::<TimeUnit>().is_err());
        assert!("ticks:".parse::<TimeUnit>().is_err());
        assert_eq!(parse_decimal_ns("1.5e-3", 1_000_000_000), Ok(1_500_000));
        assert_eq!(parse_decimal_ns("-0.0000000015", 1_000_000_000), Ok(-2));
        assert_eq!(parse_decimal_ns("+7", 1), Ok(7));
        assert!(parse_decimal_ns("1e", 1).is_err() && parse_decimal_ns("--1", 1).is_err());
        let bad = LogOptions {
            device_wrap_bits: Some(16),
            ..units("s", "s")
        };
        assert!(bad.validate().is_err());
    }
}
