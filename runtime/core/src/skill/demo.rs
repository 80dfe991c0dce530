//! Demonstrations: the CSV of a demo and its YAML sidecar.

use std::path::{Path, PathBuf};

use crate::yaml_lines::{Step, field_location, line_of, parse_yaml};
use crate::{Error, Location, ObjectPose, Pose};

use super::file::*;
use super::validate::resolve_ranges;
use super::*;

pub(super) fn load_demos(folder: &Path, spec: &SkillSpec) -> Result<Vec<Demo>, Error> {
    let demo_dir = folder.join("demos");
    let entries =
        std::fs::read_dir(&demo_dir).map_err(|e| Error::io(&demo_dir, "cannot list demos", e))?;
    let mut csvs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    csvs.sort();
    if csvs.is_empty() {
        return Err(Error::invalid(
            Location::file(&demo_dir),
            "at least one demonstration (demos/*.csv)",
            "none",
        ));
    }
    csvs.iter().map(|csv| load_demo(csv, spec)).collect()
}

/// Loads one demo CSV and its sidecar `<name>.yaml`, expressing it in the base frame.
pub fn load_demo(csv_path: &Path, spec: &SkillSpec) -> Result<Demo, Error> {
    let name = csv_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let sidecar_path = csv_path.with_extension("yaml");
    let (sidecar, sidecar_text) = if sidecar_path.exists() {
        let text = std::fs::read_to_string(&sidecar_path)
            .map_err(|e| Error::io(&sidecar_path, "cannot read", e))?;
        (parse_yaml::<DemoSidecarFile>(&sidecar_path, &text)?, text)
    } else if spec.objects.is_empty() {
        (DemoSidecarFile::default(), String::new())
    } else {
        let names: Vec<&str> = spec.objects.iter().map(|o| o.name.as_str()).collect();
        return Err(Error::invalid(
            Location::file(&sidecar_path),
            format!(
                "a sidecar recording the poses of {} at recording time",
                names.join(", ")
            ),
            "no such file",
        ));
    };

    let mut objects = Vec::with_capacity(spec.objects.len());
    for slot in &spec.objects {
        match sidecar.objects.get(&slot.name) {
            Some(p) => {
                let values = [p.x, p.y, p.z, p.yaw_deg];
                if values.iter().any(|v| !v.is_finite()) {
                    let location = field_location(
                        &sidecar_path,
                        &sidecar_text,
                        &[Step::Key("objects")],
                        &slot.name,
                    );
                    return Err(Error::invalid(
                        location,
                        "finite numbers",
                        format!("{values:?}"),
                    ));
                }
                objects.push(ObjectPose {
                    position: [p.x, p.y, p.z],
                    yaw_rad: p.yaw_deg.to_radians(),
                });
            }
            None => {
                let location = Location::at(
                    &sidecar_path,
                    line_of(&sidecar_text, &[Step::Key("objects")]),
                    format!("objects.{}", slot.name),
                );
                return Err(Error::invalid(
                    location,
                    format!(
                        "the recorded pose of `{}` ({{x, y, z, yaw_deg}})",
                        slot.name
                    ),
                    "nothing",
                ));
            }
        }
    }
    if let Some(extra) = sidecar
        .objects
        .keys()
        .find(|k| !spec.objects.iter().any(|o| &o.name == *k))
    {
        let location = field_location(&sidecar_path, &sidecar_text, &[Step::Key("objects")], extra);
        return Err(Error::invalid(
            location,
            "an object the skill declares",
            format!("`{extra}`"),
        ));
    }
    let demo_ranges = resolve_ranges(
        &sidecar_path,
        &sidecar_text,
        &[Step::Key("ranges")],
        &sidecar.ranges,
        &spec.objects,
    )?;
    let mut ranges = Vec::with_capacity(spec.objects.len());
    for (slot, skill_range) in spec.objects.iter().zip(&spec.augmentation.ranges) {
        match demo_ranges.get(&slot.name).copied().or(*skill_range) {
            Some(range) => ranges.push(range),
            None => {
                return Err(Error::invalid(
                    Location::at(&sidecar_path, None, format!("ranges.{}", slot.name)),
                    format!(
                        "a pose range for `{}` here or in skill.yaml `augmentation.objects`",
                        slot.name
                    ),
                    "none",
                ));
            }
        }
    }

    let frame_pose = match spec.demo_frame {
        Frame::Base => Pose::identity(),
        Frame::Object(idx) => objects[idx].to_pose(),
    };
    let mut samples = read_demo_csv(csv_path)?;
    for sample in &mut samples {
        sample.pose = frame_pose.compose(&sample.pose);
    }
    let duration = samples
        .last()
        .map(|s| s.t_s - samples[0].t_s)
        .unwrap_or(0.0);
    for (idx, &via) in sidecar.via_s.iter().enumerate() {
        if !(via.is_finite() && via > 0.0 && via < duration) {
            let location = field_location(
                &sidecar_path,
                &sidecar_text,
                &[Step::Key("via_s")],
                &format!("[{idx}]"),
            )
            .clone();
            return Err(Error::invalid(
                Location {
                    line: line_of(&sidecar_text, &[Step::Key("via_s")]),
                    ..location
                },
                format!("a time inside the demo (0, {duration:.3}) s"),
                via.to_string(),
            ));
        }
    }
    Ok(Demo {
        name,
        path: csv_path.to_path_buf(),
        samples,
        objects,
        via_s: sidecar.via_s,
        ranges,
    })
}

/// Reads a demo CSV (`t,px,py,pz,qx,qy,qz,qw,g`). Quaternions are made sign-continuous
/// (`q` and `-q` are the same rotation; recorders flip freely) and time is shifted to start
/// at zero.
pub fn read_demo_csv(path: &Path) -> Result<Vec<DemoSample>, Error> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .map_err(|e| csv_error(path, e))?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| csv_error(path, e))?
        .iter()
        .map(str::to_owned)
        .collect();
    if header != CSV_HEADER {
        return Err(Error::invalid(
            Location::at(path, Some(1), "header"),
            CSV_HEADER.join(","),
            header.join(","),
        ));
    }
    let mut samples: Vec<DemoSample> = Vec::new();
    let mut previous_q: Option<[f64; 4]> = None;
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(path, e))?;
        let line = record.position().map(|p| p.line() as usize);
        let mut values = [0.0f64; 9];
        for (idx, column) in CSV_HEADER.iter().enumerate() {
            let cell = record.get(idx).unwrap_or("");
            let value: f64 = cell.parse().map_err(|_| {
                Error::invalid(
                    Location::at(path, line, *column),
                    "a number",
                    format!("`{cell}`"),
                )
            })?;
            if !value.is_finite() {
                return Err(Error::invalid(
                    Location::at(path, line, *column),
                    "a finite number",
                    format!("`{cell}`"),
                ));
            }
            values[idx] = value;
        }
        let mut q = [values[4], values[5], values[6], values[7]];
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > DEMO_UNIT_TOLERANCE {
            return Err(Error::invalid(
                Location::at(path, line, "qx,qy,qz,qw"),
                "a unit quaternion",
                format!("norm {norm:.6}"),
            ));
        }
        if let Some(p) = previous_q
            && p.iter().zip(&q).map(|(a, b)| a * b).sum::<f64>() < 0.0
        {
            q = q.map(|v| -v);
        }
        previous_q = Some(q);
        let gripper = values[8];
        if !(-1.0..=1.0).contains(&gripper) {
            return Err(Error::invalid(
                Location::at(path, line, "g"),
                "a gripper command in [-1, 1]",
                gripper.to_string(),
            ));
        }
        if let Some(last) = samples.last()
            && values[0] <= last.t_s
        {
            return Err(Error::invalid(
                Location::at(path, line, "t"),
                format!("a time after {}", last.t_s),
                values[0].to_string(),
            ));
        }
        samples.push(DemoSample {
            t_s: values[0],
            pose: Pose::from_xyz_quat([values[1], values[2], values[3]], q),
            gripper,
        });
    }
    if samples.len() < MIN_DEMO_ROWS {
        return Err(Error::invalid(
            Location::file(path),
            format!("at least {MIN_DEMO_ROWS} rows"),
            format!("{} rows", samples.len()),
        ));
    }
    let t0 = samples[0].t_s;
    for sample in &mut samples {
        sample.t_s -= t0;
    }
    Ok(samples)
}

pub(super) fn csv_error(path: &Path, error: csv::Error) -> Error {
    let line = error.position().map(|p| p.line() as usize);
    Error::Parse {
        location: Location {
            path: path.to_path_buf(),
            line,
            field: None,
        },
        message: error.to_string().to_lowercase(),
    }
}
