//! Fuzzing every reader of outside input with random and mutated bytes: the sentence parsers
//! of every protocol, the dataset's CSV and JSON files, the rig and pipeline TOML (through the
//! node contracts), the frame header and payload checks with the extractor behind them, and the
//! image decoders of the dataset source. Each target starts from a fixed corpus
//! (`tests/corpus/`, and seeds built here), then mutates it with a fixed seed, so CI runs the
//! same inputs every time. Any panic fails the test and saves the input that caused it.
//!
//! A longer run: `PLUMB_FUZZ_ITERATIONS=200000 PLUMB_FUZZ_SEED=$RANDOM cargo test --release
//! --workspace --test fuzz -- --nocapture` (BENCHMARKS.md has the figures).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

use plumb_shm_types::{frame_flags, pixel_format, FrameHeader};
use std::path::{Path, PathBuf};

fn corpus(name: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus").join(name)).unwrap()
}

/// Mutations of each target after its seeds (`PLUMB_FUZZ_ITERATIONS`, 3000 by default).
fn iterations() -> usize {
    std::env::var("PLUMB_FUZZ_ITERATIONS").ok().and_then(|v| v.parse().ok()).unwrap_or(3000)
}

/// A xorshift generator: the same inputs on every run unless `PLUMB_FUZZ_SEED` says otherwise.
struct Rng(u64);

impl Rng {
    fn new(target: &str) -> Self {
        let seed = std::env::var("PLUMB_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0x5eed_u64);
        let mut h = seed ^ 0x9e37_79b9_7f4a_7c15;
        for b in target.bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
        Self(h | 1)
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// Pieces that parsers trip on: separators, numbers that are no numbers or too large, control
/// bytes, TOML and JSON structure.
const TOKENS: &[&[u8]] = &[
    b",",
    b"*",
    b"$",
    b"\n",
    b"\r\n",
    b"nan",
    b"inf",
    b"-",
    b"1e999",
    b"-1e308",
    b"=",
    b"[",
    b"]",
    b"\"",
    b"0",
    b"18446744073709551616",
    b"-9223372036854775809",
    b"\x00",
    b"\xff\xfe",
    b"\t",
    b"[[node]]",
    b"{}",
    b"\\u0000",
    b"4294967295",
    b"-1",
    b".",
    b"e",
];

fn mutate(rng: &mut Rng, seed: &[u8], seeds: &[Vec<u8>]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(v.len() + 1);
        match rng.below(9) {
            0 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] ^= 1 << rng.below(8);
            }
            1 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] = rng.next() as u8;
            }
            2 => {
                let bytes: Vec<u8> = (0..1 + rng.below(8)).map(|_| rng.next() as u8).collect();
                v.splice(at..at, bytes);
            }
            3 if !v.is_empty() => {
                let end = (at + 1 + rng.below(16)).min(v.len());
                v.drain(at.min(end)..end);
            }
            4 if !v.is_empty() => {
                let end = (at + 1 + rng.below(32)).min(v.len());
                let piece = v[at.min(end)..end].to_vec();
                v.splice(at..at, piece);
            }
            5 => {
                let other = &seeds[rng.below(seeds.len())];
                let from = rng.below(other.len() + 1);
                v.truncate(at);
                v.extend_from_slice(&other[from..]);
            }
            6 => v.truncate(at),
            _ => {
                let token = TOKENS[rng.below(TOKENS.len())];
                v.splice(at..at, token.iter().copied());
            }
        }
    }
    v
}

/// Runs `f` on every seed, then on mutations of them; a panic fails the test with the input.
fn fuzz(target: &str, seeds: Vec<Vec<u8>>, mut f: impl FnMut(&[u8])) {
    let mut rng = Rng::new(target);
    let mut one = |input: &[u8]| {
        if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(input))).is_err() {
            let path = std::env::temp_dir().join(format!("plumb-fuzz-{target}-{:016x}.bin", rng_hash(input)));
            std::fs::write(&path, input).unwrap();
            panic!(
                "fuzz {target}: panicked on the input saved in {} ({:?})",
                path.display(),
                String::from_utf8_lossy(input)
            );
        }
    };
    for s in &seeds {
        one(s);
    }
    let n = iterations();
    for _ in 0..n {
        let seed = &seeds[rng.below(seeds.len())];
        let input = mutate(&mut rng, seed, &seeds);
        one(&input);
    }
    eprintln!("fuzz {target}: {} seeds and {n} mutations, 0 panics", seeds.len());
}

fn rng_hash(input: &[u8]) -> u64 {
    input.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3))
}

#[test]
fn sentence_parsers() {
    let text = String::from_utf8(corpus("sentences.txt")).unwrap();
    let mut seeds: Vec<Vec<u8>> = text.lines().map(|l| l.as_bytes().to_vec()).collect();
    // The same sentences with their right checksums, and what the simulator's writers send.
    for l in text.lines() {
        if let Some(body) = l.strip_prefix('$').and_then(|b| b.split('*').next()) {
            seeds.push(plumb_sensors::with_checksum(body).into_bytes());
        }
    }
    let e = plumb_model::EulerDeg::new(-1.234, 0.567, 271.3);
    for (p, _) in plumb_sensors::Protocol::ALL {
        for line in plumb_sensors::write_sentence(p, &e, 0.12, 45_296.78) {
            seeds.push(line.into_bytes());
        }
    }
    fuzz("sentences", seeds, |bytes| {
        let line = String::from_utf8_lossy(bytes);
        for (p, _) in plumb_sensors::Protocol::ALL {
            let _ = plumb_sensors::SentenceReader::new(p).feed(&line);
        }
        let _ = plumb_sensors::parse_hdt(&line);
    });
}

/// A temporary dataset folder with the corpus's files.
fn dataset_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for f in ["frames.csv", "attitude.csv", "truth.json"] {
        std::fs::write(dir.path().join(f), corpus(f)).unwrap();
    }
    dir
}

#[test]
fn dataset_csv_and_json_readers() {
    let dir = dataset_dir();
    let seeds = vec![corpus("frames.csv"), corpus("attitude.csv"), corpus("truth.json")];
    let mut rng = Rng::new("dataset-files");
    fuzz("dataset", seeds, |bytes| {
        // The input goes into one of the three files, the others stay good.
        let file = ["frames.csv", "attitude.csv", "truth.json"][rng.below(3)];
        std::fs::write(dir.path().join(file), bytes).unwrap();
        let _ = plumb_runtime::dataset::read_frames(dir.path());
        let _ = plumb_runtime::dataset::read_attitude(dir.path());
        let _ = plumb_runtime::dataset::read_truth(dir.path());
        let _ = plumb_runtime::dataset::earliest_t_ns(dir.path());
        std::fs::write(dir.path().join(file), corpus(file)).unwrap();
    });
}

#[test]
fn rig_toml() {
    let rig = corpus("rig.toml");
    fuzz("rig", vec![rig], |bytes| {
        let _ = plumb_runtime::rig::Rig::from_toml_str(&String::from_utf8_lossy(bytes), "rig.toml");
    });
}

#[test]
fn pipeline_toml_through_the_node_contracts() {
    // The pipeline beside its rig and dataset, as a user's folder would be.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("rig.toml"), corpus("rig.toml")).unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    for f in ["frames.csv", "attitude.csv", "truth.json"] {
        std::fs::write(data.join(f), corpus(f)).unwrap();
    }
    let path = dir.path().join("pipeline.toml");
    let default = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline.toml")).unwrap();
    let mut accepted = 0;
    fuzz("pipeline", vec![corpus("pipeline.toml"), default], |bytes| {
        let text = String::from_utf8_lossy(bytes);
        if let Ok(cfg) = plumb_cli::registry::load_str(&text, &path) {
            accepted += usize::from(plumb_cli::registry::check(&cfg).is_ok());
        }
    });
    assert!(accepted > 0, "no input was a valid pipeline: the seeds are broken");
}

/// A synthetic pile: a bright vertical band on a darker ground, with noise.
fn pile_frame(w: usize, h: usize, channels: usize, rng: &mut Rng) -> Vec<u8> {
    let mut v = Vec::with_capacity(w * h * channels);
    for _ in 0..h {
        for x in 0..w {
            let level = if (30..62).contains(&x) { 190 } else { 70 };
            for c in 0..channels {
                v.push((level + 10 * c + rng.below(9)) as u8);
            }
        }
    }
    v
}

/// A frame as bytes: the header's fields that a source sets, then the payload.
fn frame_bytes(h: &FrameHeader, payload: &[u8]) -> Vec<u8> {
    let mut v = Vec::new();
    for f in [h.width, h.height, h.stride, h.pixel_format, h.flags] {
        v.extend_from_slice(&f.to_le_bytes());
    }
    v.extend_from_slice(payload);
    v
}

fn read_u32(bytes: &[u8], i: usize) -> u32 {
    bytes.get(4 * i..4 * i + 4).map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

#[test]
fn frame_header_payload_and_extraction() {
    let rig =
        plumb_runtime::rig::Rig::from_toml_str(&String::from_utf8(corpus("rig.toml")).unwrap(), "rig.toml").unwrap();
    let cam = rig.cameras[0].1;
    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
    let mut rng = Rng::new("frame-seeds");
    let mut seeds = Vec::new();
    for (format, channels) in [(pixel_format::GRAY8, 1), (pixel_format::RGB8, 3), (pixel_format::BAYER_RG8, 1)] {
        let header =
            FrameHeader { width: w, height: h, stride: w * channels, pixel_format: format, ..Default::default() };
        seeds.push(frame_bytes(&header, &pile_frame(w as usize, h as usize, channels as usize, &mut rng)));
    }
    let bad = FrameHeader { width: w, height: h, stride: w, flags: frame_flags::SOURCE_ERROR, ..Default::default() };
    seeds.push(frame_bytes(&bad, &[]));
    let mut extractor = plumb_vision::Extractor::new(plumb_vision::ExtractParams::default());
    let mut extracted = 0;
    fuzz("frames", seeds, |bytes| {
        let header = FrameHeader {
            width: read_u32(bytes, 0),
            height: read_u32(bytes, 1),
            stride: read_u32(bytes, 2),
            pixel_format: read_u32(bytes, 3),
            flags: read_u32(bytes, 4),
            ..Default::default()
        };
        let payload = bytes.get(20..).unwrap_or_default();
        let Ok(layout) = plumb_axis::check_header(&header, payload.len(), w, h) else { return };
        let img = plumb_vision::ImageView::new(payload, w as usize, h as usize, header.stride as usize, layout);
        if let Some(img) = img {
            extracted += 1;
            let _ = extractor.extract(&img, &cam);
        }
    });
    assert!(extracted > 0, "no frame passed the header check: the seeds are broken");
}

/// Image files of the dataset source: PNG (grey, colour, 16-bit), JPEG, and a cut PNG.
fn image_seeds(w: u32, h: u32) -> Vec<Vec<u8>> {
    let mut rng = Rng::new("image-seeds");
    let grey = image::GrayImage::from_raw(w, h, pile_frame(w as usize, h as usize, 1, &mut rng)).unwrap();
    let rgb = image::RgbImage::from_raw(w, h, pile_frame(w as usize, h as usize, 3, &mut rng)).unwrap();
    let encode = |img: image::DynamicImage, format: image::ImageFormat| {
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, format).unwrap();
        out.into_inner()
    };
    let png = encode(image::DynamicImage::ImageLuma8(grey.clone()), image::ImageFormat::Png);
    let cut = png[..png.len() / 2].to_vec();
    vec![
        png,
        encode(image::DynamicImage::ImageRgb8(rgb), image::ImageFormat::Png),
        encode(
            image::DynamicImage::ImageLuma16(image::DynamicImage::ImageLuma8(grey.clone()).to_luma16()),
            image::ImageFormat::Png,
        ),
        encode(image::DynamicImage::ImageLuma8(grey), image::ImageFormat::Jpeg),
        cut,
    ]
}

#[test]
fn image_decoders_of_the_dataset_source() {
    let (w, h) = (96, 128);
    let dir = tempfile::tempdir().unwrap();
    let path: PathBuf = dir.path().join("frame.png");
    let (mut grey, mut rgb) = (vec![0u8; (w * h) as usize], vec![0u8; (w * h * 3) as usize]);
    let mut decoded = 0;
    fuzz("images", image_seeds(w, h), |bytes| {
        std::fs::write(&path, bytes).unwrap();
        decoded += usize::from(plumb_camera::decode_frame(&path, (w, h), pixel_format::GRAY8, &mut grey).is_ok());
        let _ = plumb_camera::decode_frame(&path, (w, h), pixel_format::RGB8, &mut rgb);
    });
    assert!(decoded > 0, "no image decoded: the seeds are broken");
}
