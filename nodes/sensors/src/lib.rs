//! Attitude sensor sentences: the byte layouts of the sensors vessels carry (TSS1, `$PASHR`,
//! `$PSXN,23`, `$PHTRO` + `$HEHDT`), the paper's inclinometer readings (Eq. 22) and CSV, parsed
//! into plumb's roll ω, pitch φ and yaw κ (INTERFACES.md §1–3).
//!
//! A sentence's roll, pitch and heading map onto ω, φ, κ as the sensor gives them; device sign
//! conventions are applied afterwards from the rig (`[attitude] signs`). A bad sentence is an
//! error value naming what was wrong; nothing here panics on input.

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

impl std::str::FromStr for Protocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "csv" => Self::Csv,
            "tss1" => Self::Tss1,
            "pashr" => Self::Pashr,
            "psxn23" => Self::Psxn23,
            "phtro_hdt" => Self::PhtroHdt,
            "inclinometer" => Self::Inclinometer,
            other => {
                return Err(format!(
                    "protocol {other:?} is not one of csv, tss1, pashr, psxn23, phtro_hdt, inclinometer"
                ))
            }
        })
    }
}

/// One reading of a sentence, in the sensor's own signs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub euler: EulerDeg,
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
    Ok(Reading { euler: EulerDeg::new(roll, pitch, heading), heave_m: heave, time_of_day_s: None, good: true })
}

/// The `$PHTRO` + `$HEHDT` pair: pitch and roll from PHTRO, heading from the latest HEHDT.
#[derive(Debug, Default, Clone)]
pub struct PhtroHdt {
    heading_deg: Option<f64>,
}

impl PhtroHdt {
    /// Takes one sentence: HEHDT updates the heading (no reading), PHTRO gives a reading.
    /// PHTRO's letters: pitch `M` (bow up) is +, `P` −; roll `T` is +, `B` (port down) −, so
    /// that + is port up and bow up as in PSXN; the rig's signs adapt other conventions.
    pub fn feed(&mut self, line: &str) -> Result<Option<Reading>, ParseError> {
        let body = nmea_body(line)?;
        let f: Vec<&str> = body.split(',').collect();
        match f.first().copied() {
            Some(t) if t.ends_with("HDT") && t.len() == 5 => {
                let h = number("heading", field(&f, 1)?)?;
                if field(&f, 2)? != "T" {
                    return Err(ParseError::Field { what: "HDT true flag", value: f[2].to_string() });
                }
                self.heading_deg = Some(h);
                Ok(None)
            }
            Some("PHTRO") => {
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
                let Some(heading) = self.heading_deg else {
                    return Err(ParseError::Impossible("PHTRO before any HEHDT: no heading yet"));
                };
                Ok(Some(Reading {
                    euler: EulerDeg::new(roll, pitch, heading),
                    heave_m: None,
                    time_of_day_s: None,
                    good: true,
                }))
            }
            _ => Err(ParseError::WrongKind("$PHTRO or $--HDT")),
        }
    }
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
    Ok(Reading { euler: EulerDeg::new(v[0], v[1], v[2]), heave_m: None, time_of_day_s: None, good: true })
}

/// The paper's inclinometers: `alpha_deg,beta_deg,kappa_deg` (dual-axis α, β and the
/// single-axis κ), turned into Euler angles by Eq. 22.
pub fn parse_inclinometer(line: &str) -> Result<Reading, ParseError> {
    let v = numbers(line, 3)?;
    let euler = InclinometerDeg { alpha_deg: v[0], beta_deg: v[1], kappa_deg: v[2] }
        .to_euler()
        .ok_or(ParseError::Impossible("|sin β / cos α| > 1: not a possible inclinometer reading"))?;
    Ok(Reading { euler, heave_m: None, time_of_day_s: None, good: true })
}

/// Reads sentences of one protocol, keeping what a protocol needs between sentences.
#[derive(Debug, Clone)]
pub struct SentenceReader {
    protocol: Protocol,
    phtro: PhtroHdt,
}

impl SentenceReader {
    pub fn new(protocol: Protocol) -> Self {
        Self { protocol, phtro: PhtroHdt::default() }
    }

    /// One line: a reading, `None` for a sentence that only updates state (HEHDT), or why not.
    pub fn feed(&mut self, line: &str) -> Result<Option<Reading>, ParseError> {
        if line.trim().is_empty() {
            return Err(ParseError::Empty);
        }
        match self.protocol {
            Protocol::Csv => parse_csv(line).map(Some),
            Protocol::Tss1 => parse_tss1(line).map(Some),
            Protocol::Pashr => parse_pashr(line).map(Some),
            Protocol::Psxn23 => parse_psxn23(line).map(Some),
            Protocol::PhtroHdt => self.phtro.feed(line),
            Protocol::Inclinometer => parse_inclinometer(line).map(Some),
        }
    }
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
            with_checksum(&format!("HEHDT,{:.2},T", e.yaw_deg.rem_euclid(360.0))),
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

        let mut ph = PhtroHdt::default();
        assert!(ph.feed(&with_checksum("PHTRO,1.00,M,2.00,B")).is_err(), "no heading yet");
        assert_eq!(ph.feed(&with_checksum("HEHDT,88.31,T")).unwrap(), None);
        let r = ph.feed(&with_checksum("PHTRO,2.95,M,3.04,B")).unwrap().unwrap();
        assert_eq!((r.euler.roll_deg, r.euler.pitch_deg, r.euler.yaw_deg), (-3.04, 2.95, 88.31));
        let r = ph.feed(&with_checksum("PHTRO,0.69,P,0.82,T")).unwrap().unwrap();
        assert_eq!((r.euler.roll_deg, r.euler.pitch_deg), (0.82, -0.69));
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
            let mut got = None;
            for line in write_sentence(p, &e, -0.2, 3600.5) {
                if let Some(r) = reader.feed(&line).unwrap() {
                    got = Some(r);
                }
            }
            let r = got.unwrap();
            assert!((r.euler.roll_deg - e.roll_deg).abs() < 0.006, "{p:?}: {r:?}");
            assert!((r.euler.pitch_deg - e.pitch_deg).abs() < 0.006, "{p:?}: {r:?}");
            if p != Protocol::Tss1 {
                assert!((r.euler.yaw_deg - e.yaw_deg).abs() < 0.006, "{p:?}: {r:?}");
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
