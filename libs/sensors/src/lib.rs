//! Attitude sensor sentences: the byte layouts of the sensors vessels carry (TSS1, `$PASHR`,
//! `$PSXN,23`, `$PHTRO` + `$HEHDT`), the paper's inclinometer readings (Eq. 22) and CSV, parsed
//! into plumb's roll ω, pitch φ and yaw κ (INTERFACES.md §1–3).
//!
//! A sentence's roll, pitch and heading map onto ω, φ, κ as the sensor gives them; device sign
//! conventions are applied afterwards, once, from the rig (`[attitude] signs`). Sensors that
//! carry no heading (TSS1, `$PHTRO`) give readings without one; a gyro compass's `$--HDT` lines
//! on the same stream come out as headings of their own, which the attitude node merges by time.
//! A bad sentence is an error value naming what was wrong; nothing here panics on input.

use plumb_model::attitude::{EulerDeg, InclinometerDeg};

/// Why a sentence was not used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    #[error("empty line")]
    Empty,
    #[error("bad checksum: computed {computed:02X}, sentence says {given}")]
    Checksum { computed: u8, given: String },
    #[error("no checksum (*hh) on an NMEA sentence")]
    NoChecksum,
    #[error("not a {0} sentence")]
    WrongKind(&'static str),
    #[error("{what}: {value:?} is not valid")]
    Field { what: &'static str, value: String },
    #[error("too few fields: {0}")]
    Short(usize),
    #[error("{0}")]
    Impossible(&'static str),
}

/// The sentence formats plumb reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    Csv,
    Tss1,
    Pashr,
    Psxn23,
    PhtroHdt,
    Inclinometer,
}

impl Protocol {
    /// Every protocol, with the name it has in a rig file (`[attitude] protocol`).
    pub const ALL: [(Self, &'static str); 6] = [
        (Self::Csv, "csv"),
        (Self::Tss1, "tss1"),
        (Self::Pashr, "pashr"),
        (Self::Psxn23, "psxn23"),
        (Self::PhtroHdt, "phtro_hdt"),
        (Self::Inclinometer, "inclinometer"),
    ];

    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(p, _)| *p == self).map_or("?", |(_, n)| n)
    }
}

impl std::fmt::Display for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Protocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.iter().find(|(_, n)| *n == s).map(|(p, _)| *p).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|(_, n)| *n).collect();
            format!("protocol {s:?} is not one of {}", names.join(", "))
        })
    }
}

/// One reading of a sentence, in the sensor's own signs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Roll, pitch and heading; `yaw_deg` is 0 and meaningless when `has_heading` is false.
    pub euler: EulerDeg,
    /// Whether the sentence carries a heading (TSS1 and `$PHTRO` do not).
    pub has_heading: bool,
    /// Heave, metres, as the sensor gives it.
    pub heave_m: Option<f64>,
    /// The sensor's UTC time of day, seconds (PASHR), for stamping on the sensor's clock.
    pub time_of_day_s: Option<f64>,
    /// Whether the sensor says it is aided and settled (TSS1 status, PASHR quality).
    pub good: bool,
}

/// Checks the NMEA checksum (XOR of the characters between `$` and `*`) and returns the body
/// between them.
pub fn nmea_body(line: &str) -> Result<&str, ParseError> {
    let line = line.trim_end_matches(['\r', '\n']);
    let rest = line.strip_prefix('$').ok_or(ParseError::WrongKind("NMEA"))?;
    let (body, sum) = rest.rsplit_once('*').ok_or(ParseError::NoChecksum)?;
    let computed = body.bytes().fold(0u8, |a, b| a ^ b);
    let given = sum.trim();
    if given.len() != 2 || u8::from_str_radix(given, 16).ok() != Some(computed) {
        return Err(ParseError::Checksum { computed, given: given.to_string() });
    }
    Ok(body)
}

/// Appends the NMEA checksum to a body (for writers and tests).
pub fn with_checksum(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{sum:02X}")
}

fn number(what: &'static str, s: &str) -> Result<f64, ParseError> {
    let v: f64 = s.trim().parse().map_err(|_| ParseError::Field { what, value: s.to_string() })?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ParseError::Field { what, value: s.to_string() })
    }
}

/// A field that must be present.
fn field<'a>(f: &[&'a str], i: usize) -> Result<&'a str, ParseError> {
    f.get(i).copied().ok_or(ParseError::Short(f.len()))
}

/// TSS1: `:XXAAAA MHHHHQMRRRR MPPPP` (fixed width; roll and pitch in 0.01°, heave in cm).
pub fn parse_tss1(line: &str) -> Result<Reading, ParseError> {
    let s = line.trim_end_matches(['\r', '\n']);
    let b = s.as_bytes();
    if b.first() != Some(&b':') {
        return Err(ParseError::WrongKind("TSS1"));
    }
    if b.len() < 25 || !s.is_ascii() {
        return Err(ParseError::Short(b.len()));
    }
    for (what, range) in [("horizontal acceleration", 1..3), ("vertical acceleration", 3..7)] {
        if !s[range.clone()].bytes().all(|c| c.is_ascii_hexdigit()) {
            return Err(ParseError::Field { what, value: s[range].to_string() });
        }
    }
    let signed = |what: &'static str, sign: u8, digits: &str| -> Result<f64, ParseError> {
        if !digits.bytes().all(|c| c.is_ascii_digit()) {
            return Err(ParseError::Field { what, value: digits.to_string() });
        }
        let v = number(what, digits)?;
        match sign {
            b' ' | b'+' => Ok(v),
            b'-' => Ok(-v),
            _ => Err(ParseError::Field { what, value: (sign as char).to_string() }),
        }
    };
    let heave_cm = signed("heave", b[8], &s[9..13])?;
    let status = b[13] as char;
    if !"UuGgHhFf".contains(status) {
        return Err(ParseError::Field { what: "status", value: status.to_string() });
    }
    let roll = signed("roll", b[14], &s[15..19])? / 100.0;
    let pitch = signed("pitch", b[20], &s[21..25])? / 100.0;
    Ok(Reading {
        euler: EulerDeg::new(roll, pitch, 0.0),
        has_heading: false,
        heave_m: Some(heave_cm / 100.0),
        time_of_day_s: None,
        good: status.is_ascii_uppercase(),
    })
}

/// `hhmmss.ss` → seconds of the day.
fn time_of_day(s: &str) -> Result<f64, ParseError> {
    let bad = || ParseError::Field { what: "UTC time", value: s.to_string() };
    if s.len() < 6 || !s.is_ascii() {
        return Err(bad());
    }
    let h = number("UTC hours", &s[0..2]).map_err(|_| bad())?;
    let m = number("UTC minutes", &s[2..4]).map_err(|_| bad())?;
    let sec = number("UTC seconds", &s[4..]).map_err(|_| bad())?;
    if !(h < 24.0 && m < 60.0 && sec < 61.0 && h >= 0.0 && m >= 0.0 && sec >= 0.0) {
        return Err(bad());
    }
    Ok(h * 3600.0 + m * 60.0 + sec)
}

/// `$PASHR,hhmmss.ss,HHH.HH,T,RRR.RR,PPP.PP,heave,rr.rrr,pp.ppp,hh.hhh,QF[,IMU]*CC`.
pub fn parse_pashr(line: &str) -> Result<Reading, ParseError> {
    let body = nmea_body(line)?;
    let f: Vec<&str> = body.split(',').collect();
    if f.first() != Some(&"PASHR") {
        return Err(ParseError::WrongKind("$PASHR"));
    }
    let t = time_of_day(field(&f, 1)?)?;
    let heading = number("heading", field(&f, 2)?)?;
    let roll = number("roll", field(&f, 4)?)?;
    let pitch = number("pitch", field(&f, 5)?)?;
    let heave = f.get(6).filter(|s| !s.is_empty()).map(|s| number("heave", s)).transpose()?;
    let quality = f.get(10).and_then(|q| q.trim().parse::<u8>().ok());
    Ok(Reading {
        euler: EulerDeg::new(roll, pitch, heading),
        has_heading: true,
        heave_m: heave,
        time_of_day_s: Some(t),
        good: quality != Some(0),
    })
}

/// `$PSXN,23,roll,pitch,heading,heave*hh`.
pub fn parse_psxn23(line: &str) -> Result<Reading, ParseError> {
    let body = nmea_body(line)?;
    let f: Vec<&str> = body.split(',').collect();
    if f.first() != Some(&"PSXN") || f.get(1) != Some(&"23") {
        return Err(ParseError::WrongKind("$PSXN,23"));
    }
    let roll = number("roll", field(&f, 2)?)?;
    let pitch = number("pitch", field(&f, 3)?)?;
    let heading = number("heading", field(&f, 4)?)?;
    let heave = f.get(5).filter(|s| !s.is_empty()).map(|s| number("heave", s)).transpose()?;
    Ok(Reading {
        euler: EulerDeg::new(roll, pitch, heading),
        has_heading: true,
        heave_m: heave,
        time_of_day_s: None,
        good: true,
    })
}

/// `$--HDT,hhh.hh,T*hh` from any talker (`$HEHDT` gyro compass, `$HCHDT`, `$GPHDT`, ...): the
/// true heading, degrees. `None` when the line is NMEA but not an HDT sentence.
pub fn parse_hdt(line: &str) -> Result<Option<f64>, ParseError> {
    let body = nmea_body(line)?;
    let f: Vec<&str> = body.split(',').collect();
    match f.first() {
        Some(t) if t.len() == 5 && t.ends_with("HDT") => {
            let h = number("heading", field(&f, 1)?)?;
            if field(&f, 2)? != "T" {
                return Err(ParseError::Field { what: "HDT true flag", value: f[2].to_string() });
            }
            if !(0.0..=360.0).contains(&h) {
                return Err(ParseError::Field { what: "heading", value: f[1].to_string() });
            }
            Ok(Some(h))
        }
        _ => Ok(None),
    }
}

/// `$PHTRO,x.xx,M|P,y.yy,B|T*hh`: pitch and roll, no heading (it comes from `$--HDT`).
/// PHTRO's letters: pitch `M` (bow up) is +, `P` −; roll `T` is +, `B` (port down) −, so that +
/// is port up and bow up as in PSXN; the rig's signs adapt other conventions.
pub fn parse_phtro(line: &str) -> Result<Reading, ParseError> {
    let body = nmea_body(line)?;
    let f: Vec<&str> = body.split(',').collect();
    if f.first() != Some(&"PHTRO") {
        return Err(ParseError::WrongKind("$PHTRO"));
    }
    let pitch = number("pitch", field(&f, 1)?)?;
    let pitch = match field(&f, 2)? {
        "M" => pitch,
        "P" => -pitch,
        other => return Err(ParseError::Field { what: "pitch direction", value: other.to_string() }),
    };
    let roll = number("roll", field(&f, 3)?)?;
    let roll = match field(&f, 4)? {
        "T" => roll,
        "B" => -roll,
        other => return Err(ParseError::Field { what: "roll direction", value: other.to_string() }),
    };
    Ok(Reading {
        euler: EulerDeg::new(roll, pitch, 0.0),
        has_heading: false,
        heave_m: None,
        time_of_day_s: None,
        good: true,
    })
}

/// Numbers separated by commas (or tabs/spaces), exactly `n` of them.
fn numbers(line: &str, n: usize) -> Result<Vec<f64>, ParseError> {
    let v: Vec<&str> = line.split([',', '\t', ' ']).map(str::trim).filter(|s| !s.is_empty()).collect();
    if v.len() != n {
        return Err(ParseError::Short(v.len()));
    }
    v.iter().map(|s| number("value", s)).collect()
}

/// CSV: `roll_deg,pitch_deg,yaw_deg`.
pub fn parse_csv(line: &str) -> Result<Reading, ParseError> {
    let v = numbers(line, 3)?;
    Ok(Reading {
        euler: EulerDeg::new(v[0], v[1], v[2]),
        has_heading: true,
        heave_m: None,
        time_of_day_s: None,
        good: true,
    })
}

/// The paper's inclinometers: `alpha_deg,beta_deg,kappa_deg` (dual-axis α, β and the
/// single-axis κ), turned into Euler angles by Eq. 22.
pub fn parse_inclinometer(line: &str) -> Result<Reading, ParseError> {
    let v = numbers(line, 3)?;
    let euler = InclinometerDeg { alpha_deg: v[0], beta_deg: v[1], kappa_deg: v[2] }
        .to_euler()
        .ok_or(ParseError::Impossible("|sin β / cos α| > 1: not a possible inclinometer reading"))?;
    Ok(Reading { euler, has_heading: true, heave_m: None, time_of_day_s: None, good: true })
}

/// What one line gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sentence {
    /// An attitude reading of the rig's protocol.
    Attitude(Reading),
    /// A true heading from a `$--HDT` line, degrees (merged by time into readings without one).
    Heading(f64),
}

/// Reads the sentences of one protocol, and `$--HDT` headings beside them: a TSS1 motion
/// sensor is usually installed with a gyro compass, and both may share a port or a log.
#[derive(Debug, Clone)]
pub struct SentenceReader {
    protocol: Protocol,
}

impl SentenceReader {
    pub fn new(protocol: Protocol) -> Self {
        Self { protocol }
    }

    /// One line: a reading, a heading, or why not.
    pub fn feed(&mut self, line: &str) -> Result<Sentence, ParseError> {
        if line.trim().is_empty() {
            return Err(ParseError::Empty);
        }
        if line.trim_start().starts_with('$') && self.protocol != Protocol::Csv {
            if let Some(h) = parse_hdt(line.trim_start())? {
                return Ok(Sentence::Heading(h));
            }
        }
        let line = line.trim_start();
        match self.protocol {
            Protocol::Csv => parse_csv(line),
            Protocol::Tss1 => parse_tss1(line),
            Protocol::Pashr => parse_pashr(line),
            Protocol::Psxn23 => parse_psxn23(line),
            Protocol::PhtroHdt => parse_phtro(line),
            Protocol::Inclinometer => parse_inclinometer(line),
        }
        .map(Sentence::Attitude)
    }
}

/// Headings by time (from `$--HDT` lines), for readings that carry none: a reading takes the
/// heading interpolated between the two around its time (the shorter way round), or, before the
/// next one has arrived (a live stream), the last two carried forward at their rate. A heading
/// older than `max_age_ns` is not used: the reading then has none.
#[derive(Debug, Clone)]
pub struct HeadingTrack {
    samples: std::collections::VecDeque<(i64, f64)>,
    max_age_ns: i64,
}

impl HeadingTrack {
    const CAPACITY: usize = 4096;

    pub fn new(max_age_ns: i64) -> Self {
        Self { samples: std::collections::VecDeque::new(), max_age_ns }
    }

    /// Adds a heading at `t_ns`; one not after the newest, or not finite, is dropped.
    pub fn add(&mut self, t_ns: i64, heading_deg: f64) -> bool {
        if !heading_deg.is_finite() || self.samples.back().is_some_and(|(t, _)| *t >= t_ns) {
            return false;
        }
        if self.samples.len() == Self::CAPACITY {
            self.samples.pop_front();
        }
        self.samples.push_back((t_ns, heading_deg));
        true
    }

    /// The heading at `t_ns`, degrees in [0, 360), or `None` when no heading is near enough.
    pub fn at(&self, t_ns: i64) -> Option<f64> {
        let turn = |from: f64, to: f64| (to - from + 540.0).rem_euclid(360.0) - 180.0;
        let after = self.samples.partition_point(|(t, _)| *t < t_ns);
        let h = match (after.checked_sub(1).and_then(|i| self.samples.get(i)), self.samples.get(after)) {
            (Some(&(t0, h0)), Some(&(t1, h1))) => {
                if t1 - t0 > 2 * self.max_age_ns {
                    return None;
                }
                let f = (t_ns - t0) as f64 / (t1 - t0).max(1) as f64;
                h0 + f * turn(h0, h1)
            }
            (None, Some(&(t1, h1))) => (t1 - t_ns <= self.max_age_ns).then_some(h1)?,
            (Some(&(t1, h1)), None) => {
                if t_ns - t1 > self.max_age_ns {
                    return None;
                }
                // Carried forward at the rate of the last two, when they are close enough.
                match after.checked_sub(2).and_then(|i| self.samples.get(i)) {
                    Some(&(t0, h0)) if t1 - t0 <= self.max_age_ns => {
                        h1 + turn(h0, h1) * (t_ns - t1) as f64 / (t1 - t0).max(1) as f64
                    }
                    _ => h1,
                }
            }
            (None, None) => return None,
        };
        Some(h.rem_euclid(360.0))
    }
}

/// A gyro compass's `$HEHDT` line for a true heading (the heading a TSS1 sensor lacks).
pub fn write_hdt(heading_deg: f64) -> String {
    with_checksum(&format!("HEHDT,{:.2},T", heading_deg.rem_euclid(360.0)))
}

/// Writes a reading as a sentence of a protocol (for `plumb sim record` and tests). TSS1 has no
/// heading; PHTRO + HDT gives two lines.
pub fn write_sentence(protocol: Protocol, e: &EulerDeg, heave_m: f64, time_of_day_s: f64) -> Vec<String> {
    let sign = |v: f64| if v < 0.0 { '-' } else { ' ' };
    match protocol {
        Protocol::Tss1 => {
            let cm = (heave_m * 100.0).round();
            let r = (e.roll_deg * 100.0).round();
            let p = (e.pitch_deg * 100.0).round();
            vec![format!(
                ":000000 {}{:04}U{}{:04} {}{:04}",
                sign(cm),
                (cm.abs() as u32).min(9999),
                sign(r),
                (r.abs() as u32).min(9999),
                sign(p),
                (p.abs() as u32).min(9999)
            )]
        }
        Protocol::Pashr => {
            let t = time_of_day_s.rem_euclid(86_400.0);
            let (h, m, s) = ((t / 3600.0).floor(), ((t % 3600.0) / 60.0).floor(), t % 60.0);
            vec![with_checksum(&format!(
                "PASHR,{:02}{:02}{:06.3},{:.3},T,{:.3},{:.3},{:.3},0.010,0.010,0.050,2,1",
                h as u32,
                m as u32,
                s,
                e.yaw_deg.rem_euclid(360.0),
                e.roll_deg,
                e.pitch_deg,
                heave_m
            ))]
        }
        Protocol::Psxn23 => vec![with_checksum(&format!(
            "PSXN,23,{:.3},{:.3},{:.3},{:.3}",
            e.roll_deg,
            e.pitch_deg,
            e.yaw_deg.rem_euclid(360.0),
            heave_m
        ))],
        Protocol::PhtroHdt => vec![
            write_hdt(e.yaw_deg),
            with_checksum(&format!(
                "PHTRO,{:.2},{},{:.2},{}",
                e.pitch_deg.abs(),
                if e.pitch_deg >= 0.0 { 'M' } else { 'P' },
                e.roll_deg.abs(),
                if e.roll_deg >= 0.0 { 'T' } else { 'B' }
            )),
        ],
        Protocol::Csv => vec![format!("{},{},{}", e.roll_deg, e.pitch_deg, e.yaw_deg)],
        Protocol::Inclinometer => {
            // Eq. 22 inverted: α = φ, β = asin(sin ω · cos α).
            let a = e.pitch_deg.to_radians();
            let b = (e.roll_deg.to_radians().sin() * a.cos()).asin();
            vec![format!("{},{},{}", e.pitch_deg, b.to_degrees(), e.yaw_deg)]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tss1_example_from_facts() {
        let r = parse_tss1(":1A4770 -0016H 0429 -0680").unwrap();
        assert!((r.heave_m.unwrap() + 0.16).abs() < 1e-12);
        assert!((r.euler.roll_deg - 4.29).abs() < 1e-12);
        assert!((r.euler.pitch_deg + 6.80).abs() < 1e-12);
        assert!(r.good);
        assert!(!parse_tss1(":1A4770 -0016h 0429 -0680").unwrap().good, "lowercase status is unsettled");
        assert!(parse_tss1(":1A4770 -0016X 0429 -0680").is_err());
        assert!(parse_tss1(":1A4770 -0016H 04x9 -0680").is_err());
        assert!(parse_tss1(":1A4770 -0016H 0429").is_err());
    }

    #[test]
    fn nmea_sentences_with_negative_values_and_checksums() {
        let s = with_checksum("PSXN,23,-1.25,0.50,271.3,-0.12");
        let r = parse_psxn23(&s).unwrap();
        assert_eq!((r.euler.roll_deg, r.euler.pitch_deg, r.euler.yaw_deg), (-1.25, 0.5, 271.3));
        let bad = s.replace("-1.25", "-1.26");
        assert!(matches!(parse_psxn23(&bad), Err(ParseError::Checksum { .. })));
        assert_eq!(parse_psxn23("$PSXN,23,1,2,3,4"), Err(ParseError::NoChecksum));

        let p = with_checksum("PASHR,123456.78,84.31,T,-0.82,+0.69,-0.15,0.010,0.010,0.050,2,1");
        let r = parse_pashr(&p).unwrap();
        assert_eq!(r.time_of_day_s, Some(12.0 * 3600.0 + 34.0 * 60.0 + 56.78));
        assert_eq!((r.euler.roll_deg, r.euler.pitch_deg, r.euler.yaw_deg), (-0.82, 0.69, 84.31));
        assert!(parse_pashr(&with_checksum("PASHR,256000.00,1,T,1,1,0")).is_err(), "hour 25");

        let mut reader = SentenceReader::new(Protocol::PhtroHdt);
        let r = parse_phtro(&with_checksum("PHTRO,2.95,M,3.04,B")).unwrap();
        assert_eq!((r.euler.roll_deg, r.euler.pitch_deg, r.has_heading), (-3.04, 2.95, false));
        assert_eq!(reader.feed(&with_checksum("HEHDT,88.31,T")).unwrap(), Sentence::Heading(88.31));
        let Sentence::Attitude(r) = reader.feed(&with_checksum("PHTRO,0.69,P,0.82,T")).unwrap() else { panic!() };
        assert_eq!((r.euler.roll_deg, r.euler.pitch_deg), (0.82, -0.69));
        // A gyro compass beside a TSS1 sensor, on the same stream, from any talker.
        let mut tss = SentenceReader::new(Protocol::Tss1);
        assert_eq!(tss.feed(&with_checksum("HCHDT,271.50,T")).unwrap(), Sentence::Heading(271.5));
        assert!(tss.feed(&with_checksum("HEHDT,400.0,T")).is_err(), "not a heading");
        assert!(tss.feed(&with_checksum("HEHDT,12.0,M")).is_err(), "magnetic, not true");
        let Sentence::Attitude(r) = tss.feed(":1A4770 -0016H 0429 -0680").unwrap() else { panic!() };
        assert!(!r.has_heading);
    }

    #[test]
    fn headings_merge_by_time_across_north() {
        let mut h = HeadingTrack::new(1_000);
        assert_eq!(h.at(0), None);
        assert!(h.add(100, 359.0));
        assert!(h.add(200, 1.0));
        assert!(!h.add(150, 5.0), "out of order");
        assert!((h.at(150).unwrap() - 0.0).abs() < 1e-9, "the short way round north");
        assert!((h.at(125).unwrap() - 359.5).abs() < 1e-9);
        // Carried forward at 2°/100 ns before the next heading arrives.
        assert!((h.at(250).unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(h.at(50), Some(359.0), "held before the first, within the age");
        assert_eq!(h.at(5_000), None, "too old");
    }

    #[test]
    fn inclinometer_readings_follow_eq22() {
        // The paper's θ1 = (α, β, κ) = (2.95, 3.04, 88.31) → (ω, φ, κ) = (3.0440, 2.95, 88.31).
        let r = parse_inclinometer("2.95,3.04,88.31").unwrap();
        assert!((r.euler.roll_deg - 3.0440).abs() < 5e-5);
        assert_eq!(r.euler.pitch_deg, 2.95);
        assert!(parse_inclinometer("89.9,45,0").is_err(), "impossible reading");
    }

    #[test]
    fn writers_round_trip_through_the_readers() {
        let e = EulerDeg::new(-2.37, 1.05, 123.4);
        for p in [
            Protocol::Tss1,
            Protocol::Pashr,
            Protocol::Psxn23,
            Protocol::PhtroHdt,
            Protocol::Csv,
            Protocol::Inclinometer,
        ] {
            let mut reader = SentenceReader::new(p);
            let (mut got, mut heading) = (None, None);
            for line in write_sentence(p, &e, -0.2, 3600.5) {
                match reader.feed(&line).unwrap() {
                    Sentence::Attitude(r) => got = Some(r),
                    Sentence::Heading(h) => heading = Some(h),
                }
            }
            let mut r = got.unwrap();
            if !r.has_heading {
                r.euler.yaw_deg = heading.unwrap_or(f64::NAN);
            }
            assert!((r.euler.roll_deg - e.roll_deg).abs() < 0.006, "{p:?}: {r:?}");
            assert!((r.euler.pitch_deg - e.pitch_deg).abs() < 0.006, "{p:?}: {r:?}");
            if p != Protocol::Tss1 {
                let d = (r.euler.yaw_deg - e.yaw_deg).rem_euclid(360.0);
                assert!(d.min(360.0 - d) < 0.006, "{p:?}: {r:?}");
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn garbage_never_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..80)) {
            let line = String::from_utf8_lossy(&bytes);
            for p in [Protocol::Tss1, Protocol::Pashr, Protocol::Psxn23, Protocol::PhtroHdt, Protocol::Csv, Protocol::Inclinometer] {
                let _ = SentenceReader::new(p).feed(&line);
            }
        }

        #[test]
        fn truncated_sentences_are_errors(cut in 0usize..40) {
            let full = with_checksum("PASHR,123456.78,84.31,T,-0.82,0.69,-0.15,0.010,0.010,0.050,2,1");
            let short = &full[..cut.min(full.len() - 1)];
            proptest::prop_assert!(parse_pashr(short).is_err());
            let tss = ":1A4770 -0016H 0429 -0680";
            proptest::prop_assert!(parse_tss1(&tss[..cut.min(tss.len() - 1)]).is_err());
        }
    }
}
