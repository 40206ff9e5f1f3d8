//! `plumb sim record DATASET` writes a dataset folder from the simulator (INTERFACES.md §3);
//! `plumb replay DATASET` runs the same multi-process graph over it, the camera nodes reading
//! the frames and the attitude node `attitude.csv`, losslessly (backpressure, no frame dropped);
//! `plumb video DATASET` writes each camera's frames as a video file, which `plumb replay
//! --video` reads instead.

use anyhow::{bail, Context, Result};
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::ImageEncoder;
use plumb_runtime::csv_file;
use plumb_runtime::dataset::{read_frames, write_truth, AttitudeRecord, FrameRecord, FrameRow};
use plumb_runtime::Rig;
use plumb_sim::{Renderer, Scene};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Dataset times start here (2027-01-15), so datasets are the same from run to run.
const T0_NS: i64 = 1_800_000_000_000_000_000;

/// The scene of a file, or of the built-in default pipeline.
pub fn load_scene(path: Option<&Path>) -> Result<Scene> {
    match path {
        Some(p) => Ok(Scene::from_file(p)?),
        None => {
            let table: toml::Table = toml::from_str(crate::DEFAULT_PIPELINE)?;
            let scene =
                table.get("scene").and_then(|s| s.as_table()).context("the built-in pipeline has no [scene]")?;
            Ok(Scene::from_table(scene)?)
        }
    }
}

pub fn record(
    dataset: &Path,
    scene_path: Option<&Path>,
    (seconds, rate_hz): (f64, f64),
    attitude_log: Option<plumb_sensors::Protocol>,
    gyro_hz: f64,
) -> Result<ExitCode> {
    for (name, v) in [("--seconds", seconds), ("--rate", rate_hz)] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} must be a positive number, got {v}");
        }
    }
    if !(gyro_hz.is_finite() && gyro_hz >= 0.0) {
        bail!("--gyro-hz must be ≥ 0, got {gyro_hz}");
    }
    let scene = load_scene(scene_path)?;
    let attitude_hz = scene.sensor.rate_hz;
    std::fs::create_dir_all(dataset.join("frames")).with_context(|| format!("creating {}", dataset.display()))?;
    let output = scene.optics.output;
    let mut rig = Rig {
        cameras: scene.cameras.iter().map(|c| (c.name.clone(), c.model)).collect(),
        attitude: Default::default(),
        // A Bayer mosaic is stored as a grey PNG: the rig says what it is.
        pixel_formats: match output {
            plumb_sim::Output::Bayer(_) => {
                let f = output.pixel_format();
                scene.cameras.iter().map(|c| (c.name.clone(), f)).collect()
            }
            _ => Default::default(),
        },
        // The cameras' tone curve, as their `Gamma` feature would state it.
        gammas: scene
            .cameras
            .iter()
            .filter(|_| scene.look.gamma != 1.0)
            .map(|c| (c.name.clone(), scene.look.gamma))
            .collect(),
    };
    rig.attitude.signs = scene.sensor.signs;
    // What the sensor's datasheet would say, as an operator enters it: its noise and its bias.
    rig.attitude.sigma_deg = [scene.sensor.noise_deg; 3];
    rig.attitude.bias_deg = scene.sensor.bias_deg.map(f64::abs);
    if let Some(p) = attitude_log {
        rig.attitude.protocol = p;
        rig.attitude.latency_ms = scene.sensor.latency_ms;
    }
    std::fs::write(dataset.join("rig.toml"), rig.to_toml()?)
        .with_context(|| format!("writing {}/rig.toml", dataset.display()))?;
    let period = (1e9 / rate_hz).round() as i64;
    let frames = ((seconds * rate_hz).round() as usize).max(1);
    let mut frame_rows = Vec::new();
    let mut renderers: Vec<Renderer> = scene.cameras.iter().map(|_| Renderer::new()).collect();
    for k in 0..frames {
        let t = T0_NS + k as i64 * period;
        let t_s = (t - T0_NS) as f64 / 1e9;
        let bpp = output.bytes_per_pixel();
        let colour = if bpp == 3 { image::ExtendedColorType::Rgb8 } else { image::ExtendedColorType::L8 };
        for (c, cam) in scene.cameras.iter().enumerate() {
            let (w, h) = (cam.model.intrinsics.width, cam.model.intrinsics.height);
            let mut img = vec![0u8; (w * h) as usize * bpp];
            renderers[c].render(&scene, &cam.model, c, t_s, k as u64, &mut img, w as usize * bpp);
            // A look whose JPEG carries chroma at half resolution is written as that JPEG file,
            // so a replay reads (and flags) it as it would a camera's; any other frame as PNG,
            // which keeps the pixels as rendered.
            let jpeg = renderers[c].last_jpeg().filter(|_| scene.subsampled_chroma());
            let file = format!("frames/{}_{k:06}.{}", cam.name, if jpeg.is_some() { "jpg" } else { "png" });
            let path = dataset.join(&file);
            match jpeg {
                Some(bytes) => std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?,
                None => {
                    let out = std::io::BufWriter::new(
                        std::fs::File::create(&path).with_context(|| format!("{}", path.display()))?,
                    );
                    PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Sub)
                        .write_image(&img, w, h, colour)
                        .with_context(|| format!("writing {}", path.display()))?;
                }
            }
            frame_rows.push(FrameRecord { t_ns: t, camera: cam.name.clone(), file });
        }
    }
    csv_file::write(&dataset.join("frames.csv"), &frame_rows)?;
    // The simulated sensor, bracketing the frames by half a second on each side: attitude.csv
    // stamped on the sensor's time, or attitude.log stamped on arrival (time + latency).
    let mut noise = plumb_sim::Gauss::new(scene.look.seed ^ 0xA771);
    let (mut lines, mut samples) = (String::new(), Vec::new());
    let step = 1e9 / attitude_hz;
    // The sensor is not synchronised with the cameras: its samples fall 17 ms off the frame grid.
    let (first, last) = (T0_NS - 483_000_000, T0_NS + (frames as i64 - 1) * period + 500_000_000);
    let latency_ns = (scene.sensor.latency_ms * 1e6).round() as i64;
    let mut j = 0i64;
    loop {
        let t = first + (j as f64 * step).round() as i64;
        if t > last {
            break;
        }
        let t_s = (t - T0_NS) as f64 / 1e9;
        let e = plumb_sim::sensor_reading(&scene, t_s, &mut noise);
        match attitude_log {
            None => samples.push(AttitudeRecord {
                t_ns: t,
                roll_deg: e.roll_deg,
                pitch_deg: e.pitch_deg,
                yaw_deg: e.yaw_deg,
            }),
            Some(p) => {
                let tod = t.rem_euclid(86_400_000_000_000) as f64 / 1e9;
                for sentence in plumb_sensors::write_sentence(p, &e, scene.heave_at(t_s) / 1e3, tod) {
                    writeln!(lines, "{}\t{sentence}", t + latency_ns)?;
                }
            }
        }
        j += 1;
    }
    // A gyro compass beside a sensor that gives no heading: $HEHDT lines in the same log, on
    // their own grid (not the sensor's), with the sensor's noise.
    if attitude_log == Some(plumb_sensors::Protocol::Tss1) && gyro_hz > 0.0 {
        let step = 1e9 / gyro_hz;
        let mut j = 0i64;
        let mut hdt = Vec::new();
        loop {
            let t = first + 31_000_000 + (j as f64 * step).round() as i64;
            if t > last {
                break;
            }
            let e = plumb_sim::sensor_reading(&scene, (t - T0_NS) as f64 / 1e9, &mut noise);
            hdt.push((t + latency_ns, plumb_sensors::write_hdt(e.yaw_deg)));
            j += 1;
        }
        // Merge both streams in arrival order, as one port would carry them.
        let mut all: Vec<(i64, String)> = lines
            .lines()
            .filter_map(|l| l.split_once('\t').and_then(|(t, s)| Some((t.parse().ok()?, s.to_string()))))
            .chain(hdt)
            .collect();
        all.sort_by_key(|(t, _)| *t);
        lines = all.into_iter().map(|(t, s)| format!("{t}\t{s}\n")).collect();
    }
    match attitude_log {
        None => csv_file::write(&dataset.join("attitude.csv"), &samples)?,
        Some(_) => std::fs::write(dataset.join("attitude.log"), lines)?,
    }
    write_truth(dataset, &scene.axis_global)?;
    plumb_runtime::outln!(
        "recorded {frames} frame pairs at {rate_hz} Hz and attitude at {attitude_hz} Hz into {}",
        dataset.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// A camera's frame rate in a dataset, from the median gap between its frames (10 Hz when it
/// has fewer than two).
pub fn frame_rate_hz(frames: &[FrameRow], camera: &str) -> f64 {
    let mut gaps: Vec<i64> = frames
        .iter()
        .filter(|f| f.camera == camera)
        .map(|f| f.t_ns)
        .collect::<Vec<_>>()
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|g| *g > 0)
        .collect();
    gaps.sort_unstable();
    gaps.get(gaps.len() / 2).map_or(10.0, |g| 1e9 / *g as f64).clamp(0.01, 1000.0)
}

/// The video file of `camera` in a folder written by [`encode_video`].
fn video_of(dir: &Path, camera: &str) -> Option<PathBuf> {
    ["mkv", "avi"].iter().map(|ext| dir.join(format!("{camera}.{ext}"))).find(|p| p.is_file())
}

/// `plumb video`: each camera's frames of a dataset as one video file, `OUT/<camera>.mkv` (or
/// `.avi` for Motion JPEG), at the dataset's frame rate. Its presentation time 0 is the camera's
/// first frame, so `plumb replay --video OUT` exposes each frame at its recorded time.
pub fn encode_video(dataset: &Path, out: &Path, codec: plumb_vision::video::Codec) -> Result<ExitCode> {
    let rig = Rig::from_file(&dataset.join("rig.toml"))?;
    let frames = read_frames(dataset)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    for (camera, _) in &rig.cameras {
        let mine: Vec<&FrameRow> = frames.iter().filter(|f| &f.camera == camera).collect();
        let Some(first) = mine.first() else { bail!("{}: no frames of camera {camera}", dataset.display()) };
        let fps = frame_rate_hz(&frames, camera);
        // A frame off the constant rate would be exposed at the wrong time on replay.
        let off_ns = mine
            .iter()
            .enumerate()
            .map(|(k, f)| (f.t_ns - first.t_ns - (k as f64 * 1e9 / fps).round() as i64).abs())
            .max()
            .unwrap_or(0);
        if off_ns > 1_000_000 {
            bail!("camera {camera}: its frames are not at a constant rate ({:.1} ms off {fps:.3} Hz); a video holds only that", off_ns as f64 / 1e6);
        }
        let path = out.join(format!("{camera}.{}", codec.extension()));
        let mut writer = None;
        for f in &mine {
            let img = image::open(&f.file).with_context(|| format!("{}", f.file.display()))?;
            let colour = img.color().has_color();
            let size = (img.width(), img.height());
            let w = match writer.as_mut() {
                Some(w) => w,
                None => writer.insert(plumb_vision::video::Writer::create(&path, codec, fps, size, colour)?),
            };
            if colour {
                w.write(img.to_rgb8().as_raw())?;
            } else {
                w.write(img.to_luma8().as_raw())?;
            }
        }
        if let Some(w) = writer {
            w.finish()?;
        }
        plumb_runtime::outln!("{}: {} frames of {camera} at {fps:.3} Hz ({codec:?})", path.display(), mine.len());
    }
    Ok(ExitCode::SUCCESS)
}

/// The pipeline that replays a dataset: the default graph with dataset sources (or, with
/// `video`, each camera's video file from [`encode_video`]).
///
/// `rig` replaces the dataset's own `rig.toml` (e.g. a rig from the calibration tools).
pub fn replay_pipeline(dataset: &Path, speed: f64, rig: Option<&Path>, video: Option<&Path>) -> Result<String> {
    let dataset = std::fs::canonicalize(dataset).with_context(|| format!("{}", dataset.display()))?;
    let rig_path = match rig {
        Some(r) => std::fs::canonicalize(r).with_context(|| format!("--rig {}", r.display()))?,
        None => dataset.join("rig.toml"),
    };
    let rig = Rig::from_file(&rig_path)?;
    let frames = read_frames(&dataset)?;
    if frames.is_empty() {
        bail!("{}: no frames", dataset.join("frames.csv").display());
    }
    // The frame rate, from the median gap between one camera's frames.
    let rate_hz = frame_rate_hz(&frames, &rig.cameras[0].0);
    // Built as a table and written by the toml crate, so paths with any characters stay intact.
    use toml::Value;
    let table = |pairs: Vec<(&str, Value)>| -> Value {
        Value::Table(pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
    };
    let d = Value::from(dataset.display().to_string());
    let mut nodes = Vec::new();
    for (name, _) in &rig.cameras {
        let mut camera = vec![
            ("name", format!("camera-{name}").into()),
            ("kind", "camera".into()),
            ("camera", name.as_str().into()),
            ("speed", speed.into()),
        ];
        match video {
            None => camera.extend([("source", "dataset".into()), ("dataset", d.clone())]),
            Some(dir) => {
                let file = video_of(dir, name)
                    .with_context(|| format!("{}: no video of camera {name} (plumb video)", dir.display()))?;
                let file = std::fs::canonicalize(&file).with_context(|| format!("{}", file.display()))?;
                let start_ns = frames.iter().find(|f| &f.camera == name).map_or(0, |f| f.t_ns);
                camera.extend([
                    ("source", "video".into()),
                    ("file", file.display().to_string().into()),
                    ("start_ns", start_ns.into()),
                ]);
            }
        }
        nodes.push(table(camera));
    }
    nodes.push(table(vec![
        ("name", "attitude".into()),
        ("kind", "attitude".into()),
        ("source", "dataset".into()),
        ("dataset", d.clone()),
        ("speed", speed.into()),
    ]));
    for (name, _) in &rig.cameras {
        nodes.push(table(vec![
            ("name", format!("axis-{name}").into()),
            ("kind", "axis".into()),
            ("camera", name.as_str().into()),
        ]));
    }
    // Cameras that are not triggered together pair by nearest time, within half a period.
    // Replay can afford to wait for the samples after an exposure: smooth the attitude noise.
    nodes.push(table(vec![
        ("name", "fusion".into()),
        ("kind", "fusion".into()),
        ("pair_tolerance_ms", (500.0 / rate_hz).into()),
        ("attitude_smoothing_ms", 250.0.into()),
        ("attitude_wait_ms", 1000.0.into()),
    ]));
    let mut publish = vec![("name", "publish".into()), ("kind", "publish".into())];
    if dataset.join("truth.json").exists() {
        publish.push(("truth_from", d.clone()));
    }
    nodes.push(table(publish));
    let pipeline = table(vec![
        ("pipeline", table(vec![("iceoryx_prefix", "plumb_replay_".into()), ("frame_rate_hz", rate_hz.into())])),
        // Lossless: backpressure, so no frame is dropped.
        (
            "services",
            table(vec![("lossless", true.into()), ("frames_buffer", 2.into()), ("messages_buffer", 64.into())]),
        ),
        ("rig", table(vec![("file", rig_path.display().to_string().into())])),
        ("node", Value::Array(nodes)),
    ]);
    let title = dataset.display().to_string().replace(['\n', '\r'], " ");
    Ok(format!("# Replay of {title}, written by plumb replay.\n\n{}", toml::to_string(&pipeline)?))
}

pub fn replay(
    dataset: &Path,
    out: Option<PathBuf>,
    speed: f64,
    rig: Option<&Path>,
    video: Option<&Path>,
) -> Result<ExitCode> {
    if !(speed.is_finite() && speed >= 0.0) {
        bail!("--speed must be ≥ 0 (0 = as fast as the graph goes), got {speed}");
    }
    let text = replay_pipeline(dataset, speed, rig, video)?;
    let out = out.unwrap_or_else(|| PathBuf::from("out"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join("pipeline.toml");
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    crate::launcher::run(Some(path), None, Some(out))
}
