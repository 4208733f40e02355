//! The paper's interactive simulation: every second it stops and asks for a
//! speed and a road-wheel angle, shows the predicted trailer heading for the
//! current steering, and goes on. A person can stand still, try steering
//! angles, watch the prediction, then reverse with the best one.
//!
//! Generic over the reader and writer so it runs in a plain terminal and in
//! tests alike; `on_step` lets the command write an overlay PNG per step.
//!
//! The session's folder ([`SessionFolder`]) follows the output rule of
//! [`crate::files::outputs`]: new, empty or an earlier session's, whose
//! files (and only those) are replaced. Its manifest is rewritten after
//! every file, so a session ended by Ctrl-C is still known as ours.

use crate::config::Config;
use crate::core::model::{Controls, RigState};
use crate::core::predict::{Prediction, PredictionInput};
use crate::files::outputs::{self, FolderKind, Input, Manifest, OutputError, io_error};
use crate::sim::scenario::{Segment, Slot};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// The folder a session writes into, with its manifest kept current.
#[derive(Debug)]
pub struct SessionFolder {
    path: PathBuf,
    files: Vec<String>,
}

impl SessionFolder {
    /// Refuses `path` unless it is new, empty or an earlier session's
    /// folder, and when it is or holds one of `inputs`; removes the earlier
    /// session's files.
    pub fn open(path: &Path, inputs: &[Input]) -> Result<Self, OutputError> {
        outputs::refuse_inputs("--out", path, true, inputs)?;
        let old = outputs::check_folder(path, FolderKind::InteractiveSession)?;
        std::fs::create_dir_all(path).map_err(io_error(path))?;
        for file in old.map(|m| m.files).unwrap_or_default() {
            if !file.ends_with('/') {
                let file = path.join(file);
                std::fs::remove_file(&file).map_err(io_error(&file))?;
            }
        }
        let folder = Self {
            path: path.to_owned(),
            files: Vec::new(),
        };
        folder.write_manifest()?;
        Ok(folder)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records `name` (written into the folder) in the manifest.
    pub fn wrote(&mut self, name: &str) -> Result<(), OutputError> {
        self.files.push(name.to_owned());
        self.write_manifest()
    }

    fn write_manifest(&self) -> Result<(), OutputError> {
        Manifest::new(FolderKind::InteractiveSession, self.files.clone()).write(&self.path)
    }
}

/// The session as a scenario to replay: the config (a path valid from the
/// session's folder), the start pose, the slot of the scenario it started
/// from, and one segment per step.
pub fn scenario_toml(
    config: &Path,
    start: &RigState,
    slot: Option<&Slot>,
    segments: &[Segment],
) -> String {
    let mut toml = format!(
        "# Recorded by `trailer-advisor sim --interactive`.\nconfig = {:?}\ndescription = \"interactive session\"\n\n[start]\nx_m = {:?}\ny_m = {:?}\nheading_deg = {:?}\nhitch_deg = {:?}\n",
        config.display().to_string(),
        start.rear_axle().x,
        start.rear_axle().y,
        start.vehicle_yaw_rad().to_degrees(),
        start.hitch_angle_rad().to_degrees()
    );
    if let Some(s) = slot {
        toml.push_str(&format!(
            "\n[slot]\nx_m = {:?}\ny_m = {:?}\nheading_deg = {:?}\nlength_m = {:?}\nwidth_m = {:?}\n",
            s.x_m, s.y_m, s.heading_deg, s.length_m, s.width_m
        ));
    }
    for s in segments {
        toml.push_str(&format!(
            "\n[[segment]]\nduration_s = {:?}\nspeed_mps = {:?}\nsteer_deg = {:?}\n",
            s.duration_s, s.speed_mps, s.steer_deg
        ));
    }
    toml
}

/// What one step showed.
#[derive(Debug, Clone)]
pub struct Step {
    pub time_s: f64,
    pub state: RigState,
    pub controls: Controls,
    pub prediction: Prediction,
}

/// Parses `"<speed m/s> <steer deg>"`; `None` for quit.
fn parse(line: &str, config: &Config) -> Result<Option<(f64, f64)>, String> {
    let line = line.trim();
    if line.eq_ignore_ascii_case("q") || line.eq_ignore_ascii_case("quit") {
        return Ok(None);
    }
    let mut parts = line.split_whitespace();
    let (Some(v), Some(d), None) = (parts.next(), parts.next(), parts.next()) else {
        return Err("expected two numbers: speed in m/s (negative = reverse) and road-wheel angle in deg, or q".into());
    };
    let v: f64 = v
        .parse()
        .map_err(|_| format!("speed {v:?}: expected a number in m/s"))?;
    let d: f64 = d
        .parse()
        .map_err(|_| format!("steering {d:?}: expected a number in deg"))?;
    let vmax = config.prediction.max_speed_mps;
    let lock = config.vehicle.max_road_wheel_angle_deg;
    if !(-vmax..=vmax).contains(&v) {
        return Err(format!("speed {v}: expected -{vmax}..={vmax} m/s"));
    }
    if !(-lock..=lock).contains(&d) {
        return Err(format!("steering {d}: expected -{lock}..={lock} deg"));
    }
    Ok(Some((v, d)))
}

/// Runs until `q` or end of input; returns the segments chosen.
pub fn run(
    config: &Config,
    start: RigState,
    input: &mut impl BufRead,
    output: &mut impl Write,
    mut on_step: impl FnMut(&Step) -> std::io::Result<()>,
) -> std::io::Result<Vec<Segment>> {
    let geometry = config.geometry();
    let predictor = config.predictor();
    let mut state = start;
    let mut controls = Controls {
        speed_mps: 0.0,
        road_wheel_angle_rad: 0.0,
    };
    let mut time_s = 0.0;
    let mut segments = Vec::new();
    loop {
        let prediction = predictor.predict(&PredictionInput {
            hitch_angle_rad: state.hitch_angle_rad(),
            road_wheel_angle_rad: controls.road_wheel_angle_rad,
            speed_mps: controls.speed_mps,
            requested_virtual_steer_rad: None,
        });
        let step = Step {
            time_s,
            state,
            controls,
            prediction,
        };
        on_step(&step)?;
        let p = &step.prediction;
        writeln!(
            output,
            "t = {time_s:.0} s  hitch {:+.1} deg  trailer heading {:+.1} deg  predicted heading change {:+.2} deg \
             (reversing {:.0} s at {:.1} m/s)  jackknife {:.1} deg  distance to jackknife {}",
            no_minus_zero(state.hitch_angle_rad().to_degrees(), 1),
            no_minus_zero(state.trailer_yaw_rad().to_degrees(), 1),
            no_minus_zero(p.trailer_heading_change_rad.to_degrees(), 2),
            predictor.horizon.duration_s,
            p.preview_speed_mps.abs(),
            p.jackknife.angle_rad.to_degrees(),
            p.distance_to_jackknife_m
                .map_or_else(|| "-".to_owned(), |d| format!("{d:.1} m")),
        )?;
        let (speed, steer_deg) = loop {
            write!(
                output,
                "speed [m/s] and road-wheel angle [deg] (q to quit)> "
            )?;
            output.flush()?;
            let mut line = String::new();
            if input.read_line(&mut line)? == 0 {
                writeln!(output)?;
                return Ok(segments);
            }
            match parse(&line, config) {
                Ok(Some(choice)) => break choice,
                Ok(None) => return Ok(segments),
                Err(message) => writeln!(output, "  {message}")?,
            }
        };
        controls = Controls {
            speed_mps: speed,
            road_wheel_angle_rad: steer_deg.to_radians(),
        };
        state = geometry.integrate(state, controls, 1.0, 0.001, |_, _| {});
        time_s += 1.0;
        segments.push(Segment {
            duration_s: 1.0,
            speed_mps: speed,
            steer_deg,
        });
    }
}

/// `value` rounded to `decimals`, with a value that rounds to zero made
/// +0, so that `{:+.2}` prints `+0.00`, not `-0.00`.
fn no_minus_zero(value: f64, decimals: i32) -> f64 {
    let scale = 10f64.powi(decimals);
    (value * scale).round() / scale + 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn config() -> Config {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml");
        Config::load(&path).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn steps_a_second_at_a_time_and_survives_bad_lines() {
        let config = config();
        let mut input = "0 10\nfast left\n-1 99\n-1 10\n-1 10\nq\n".as_bytes();
        let mut output = Vec::new();
        let mut steps = Vec::new();
        let segments = run(
            &config,
            RigState::at_origin(0.0),
            &mut input,
            &mut output,
            |s| {
                steps.push(s.clone());
                Ok(())
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let text = String::from_utf8_lossy(&output);
        assert!(text.contains("speed \"fast\": expected a number"), "{text}");
        assert!(
            text.contains("steering 99: expected -33..=33 deg"),
            "{text}"
        );
        assert_eq!(segments.len(), 3);
        assert_eq!(steps.len(), 4);
        // Standing still with 10 deg: the preview reverses at the nominal 1 m/s.
        assert_eq!(steps[1].prediction.preview_speed_mps, -1.0);
        assert_eq!(steps[1].state, steps[0].state);
        // The step-2 prediction (reversing 1 s at 1 m/s with 10 deg) is where
        // the trailer heading goes in the next second of reversing.
        let predicted = steps[1].prediction.trailer_heading_change_rad;
        let actual = steps[2].state.trailer_yaw_rad() - steps[1].state.trailer_yaw_rad();
        assert!((predicted - actual).abs() < 1e-6, "{predicted} vs {actual}");
    }
}
