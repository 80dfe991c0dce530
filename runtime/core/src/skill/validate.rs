//! From the parsed files to a checked [`SkillSpec`]: every range, frame, slot and
//! example validated, each error naming its file, line and field.

use std::collections::BTreeMap;
use std::path::Path;

use crate::robot::{RobotSet, check_box};
use crate::semantics::Literal;
use crate::yaml_lines::{Step, check_range, field_location};
use crate::{Error, Location};

use super::file::*;
use super::*;

pub(super) fn check_positive(
    location: impl FnOnce() -> Location,
    value: f64,
    expected: &str,
) -> Result<(), Error> {
    if !value.is_finite() || value <= 0.0 {
        return Err(Error::invalid(location(), expected, value.to_string()));
    }
    Ok(())
}

pub(super) fn validate_spec(
    folder: &Path,
    path: &Path,
    text: &str,
    file: SkillFile,
    robots: &RobotSet,
) -> Result<SkillSpec, Error> {
    let at = |field: &str| field_location(path, text, &[], field);
    let folder_name = folder
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if file.id != folder_name {
        return Err(Error::invalid(
            at("id"),
            format!("the folder name `{folder_name}`"),
            format!("`{}`", file.id),
        ));
    }
    if robots.get(&file.robot).is_none() {
        let known: Vec<&str> = robots.robots.iter().map(|r| r.id.as_str()).collect();
        return Err(Error::invalid(
            at("robot"),
            format!("one of the robots in robots/ ({})", known.join(", ")),
            format!("`{}`", file.robot),
        ));
    }
    if file.description.trim().is_empty() {
        return Err(Error::invalid(
            at("description"),
            "a sentence describing the skill",
            "an empty string",
        ));
    }

    let mut objects = Vec::new();
    for (role, key, slots) in [
        (SlotRole::Parameter, "parameters", &file.parameters),
        (SlotRole::Fixture, "fixtures", &file.fixtures),
    ] {
        for (idx, slot) in slots.iter().enumerate() {
            if objects.iter().any(|o: &ObjectSlot| o.name == slot.name) || slot.name == "base" {
                let location =
                    field_location(path, text, &[Step::Key(key), Step::Index(idx)], "name");
                return Err(Error::invalid(
                    location,
                    "a unique object name other than `base`",
                    format!("`{}`", slot.name),
                ));
            }
            objects.push(ObjectSlot {
                name: slot.name.clone(),
                kind: slot.kind.clone(),
                role,
            });
        }
    }
    let frame_of = |field: &str, name: &str| -> Result<Frame, Error> {
        if name == "base" {
            return Ok(Frame::Base);
        }
        match objects.iter().position(|o| o.name == name) {
            Some(idx) => Ok(Frame::Object(idx)),
            None => {
                let names: Vec<&str> = std::iter::once("base")
                    .chain(objects.iter().map(|o| o.name.as_str()))
                    .collect();
                Err(Error::invalid(
                    at(field),
                    format!("`base` or a declared object ({})", names.join(", ")),
                    format!("`{name}`"),
                ))
            }
        }
    };
    let demo_frame = frame_of("demo_frame", file.demo_frame.as_deref().unwrap_or("base"))?;
    let default_anchor = if objects.is_empty() {
        "base"
    } else {
        objects[0].name.as_str()
    };
    let anchor = frame_of("anchor", file.anchor.as_deref().unwrap_or(default_anchor))?;

    let dmp = validate_dmp(path, text, &file.dmp)?;
    let augmentation = validate_augmentation(path, text, &file.augmentation, &objects, anchor)?;
    let slot_names: Vec<&str> = objects.iter().map(|slot| slot.name.as_str()).collect();
    let parse_literals = |field: &str, texts: &[String]| -> Result<Vec<Literal>, Error> {
        texts
            .iter()
            .enumerate()
            .map(|(index, literal)| {
                Literal::parse(literal, &slot_names).map_err(|why| {
                    Error::invalid(
                        Location::at(
                            path,
                            field_location(path, text, &[], field).line,
                            format!("{field}[{index}]"),
                        ),
                        format!(
                            "a literal `name`, `name(slot, ...)` or `not ...` over the slots ({}), `_` or a `?variable`",
                            slot_names.join(", ")
                        ),
                        why,
                    )
                })
            })
            .collect()
    };
    let temperature = file.sampling.temperature;
    if !(0.0..=2.0).contains(&temperature) {
        return Err(Error::invalid(
            field_location(path, text, &[Step::Key("sampling")], "temperature"),
            "a sampling temperature in [0, 2]",
            temperature.to_string(),
        ));
    }
    if let Some(placement) = &file.placement {
        let placement_at =
            |field: &str| field_location(path, text, &[Step::Key("placement")], field);
        if anchor == Frame::Base {
            return Err(Error::invalid(
                at("placement"),
                "placement spots in an object's frame: an `anchor` object (or a first object)",
                "spots with the anchor at `base`",
            ));
        }
        if placement.spots_m.is_empty() {
            return Err(Error::invalid(
                placement_at("spots_m"),
                "at least one spot",
                "an empty list",
            ));
        }
        if let Some(spot) = placement
            .spots_m
            .iter()
            .find(|spot| !spot.iter().all(|v| v.is_finite()))
        {
            return Err(Error::invalid(
                placement_at("spots_m"),
                "finite (x, y) spots in metres",
                format!("{spot:?}"),
            ));
        }
        check_positive(
            || placement_at("clearance_m"),
            placement.clearance_m,
            "a positive clearance in metres",
        )?;
    }
    let requires = parse_literals("requires", &file.requires)?;
    let effects = parse_literals("effects", &file.effects)?;
    let bound: Vec<&str> = requires
        .iter()
        .filter(|literal| !literal.negated)
        .flat_map(|literal| literal.variables())
        .collect();
    for (field, literals) in [("requires", &requires), ("effects", &effects)] {
        for (index, literal) in literals.iter().enumerate() {
            let field_is_positive_requires = field == "requires" && !literal.negated;
            if let Some(free) = literal
                .variables()
                .find(|name| !field_is_positive_requires && !bound.contains(name))
            {
                return Err(Error::invalid(
                    Location::at(
                        path,
                        field_location(path, text, &[], field).line,
                        format!("{field}[{index}]"),
                    ),
                    "every `?variable` bound by a positive `requires` literal",
                    format!("`?{free}` appears in no positive `requires` literal"),
                ));
            }
        }
    }
    let spec = SkillSpec {
        id: SkillId(file.id),
        robot: file.robot,
        description: file.description,
        objects,
        demo_frame,
        anchor,
        dmp,
        augmentation,
        planner_examples: file.planner.examples,
        requires,
        effects,
        simulation: file.simulation,
        sampling: file.sampling,
        placement: file.placement,
    };
    Ok(spec)
}

/// Most basis functions per DMP dimension.
pub const MAX_N_BASIS: usize = 2_000;
/// Smallest DMP integration step, seconds (a step written in the wrong unit would
/// otherwise build forcing tables of millions of rows).
pub const MIN_DT_S: f64 = 1e-4;
/// Most augmented trajectories per skill.
pub const MAX_AUGMENTED: usize = 100_000;
/// Most draws per augmented trajectory.
pub const MAX_ATTEMPTS: usize = 10_000;

/// The `dmp:` section: gains, basis functions, the integration step.
fn validate_dmp(path: &Path, text: &str, d: &DmpFile) -> Result<DmpSettings, Error> {
    let dmp_at = |field: &str| field_location(path, text, &[Step::Key("dmp")], field);
    if !(2..=MAX_N_BASIS).contains(&d.n_basis) {
        return Err(Error::invalid(
            dmp_at("n_basis"),
            format!("2 to {MAX_N_BASIS} basis functions"),
            d.n_basis.to_string(),
        ));
    }
    check_positive(|| dmp_at("alpha_y"), d.alpha_y, "a positive gain")?;
    let beta_y = d.beta_y.unwrap_or(d.alpha_y / 4.0);
    check_positive(|| dmp_at("beta_y"), beta_y, "a positive gain")?;
    check_positive(
        || dmp_at("dt_s"),
        d.dt_s,
        "a positive integration step in seconds",
    )?;
    if !(MIN_DT_S..=0.05).contains(&d.dt_s) {
        return Err(Error::invalid(
            dmp_at("dt_s"),
            format!("an integration step of {MIN_DT_S} to 0.05 s"),
            d.dt_s.to_string(),
        ));
    }
    check_positive(
        || dmp_at("min_scaling_span_m"),
        d.min_scaling_span_m,
        "a positive span in metres",
    )?;
    Ok(DmpSettings {
        n_basis: d.n_basis,
        alpha_y: d.alpha_y,
        beta_y,
        basis_spacing: d.basis_spacing,
        dt_s: d.dt_s,
        min_scaling_span_m: d.min_scaling_span_m,
    })
}

/// The `augmentation:` section: counts, object ranges, the start's jitter and region.
fn validate_augmentation(
    path: &Path,
    text: &str,
    aug: &AugmentationFile,
    objects: &[ObjectSlot],
    anchor: Frame,
) -> Result<AugmentationSettings, Error> {
    let aug_at = |field: &str| field_location(path, text, &[Step::Key("augmentation")], field);
    if !(1..=MAX_AUGMENTED).contains(&aug.count) {
        return Err(Error::invalid(
            aug_at("count"),
            format!("1 to {MAX_AUGMENTED} trajectories"),
            aug.count.to_string(),
        ));
    }
    if !(1..=MAX_ATTEMPTS).contains(&aug.max_attempts) {
        return Err(Error::invalid(
            aug_at("max_attempts"),
            format!("1 to {MAX_ATTEMPTS} draws per trajectory"),
            aug.max_attempts.to_string(),
        ));
    }
    let ranges_at = [Step::Key("augmentation"), Step::Key("objects")];
    let skill_ranges = resolve_ranges(path, text, &ranges_at, &aug.objects, objects)?;
    let start_at = [Step::Key("augmentation"), Step::Key("start")];
    if !(aug.start.jitter_m.is_finite() && aug.start.jitter_m >= 0.0) {
        return Err(Error::invalid(
            field_location(path, text, &start_at, "jitter_m"),
            "a jitter of 0 m or more",
            aug.start.jitter_m.to_string(),
        ));
    }
    if !(aug.start.jitter_deg.is_finite() && aug.start.jitter_deg >= 0.0) {
        return Err(Error::invalid(
            field_location(path, text, &start_at, "jitter_deg"),
            "a jitter of 0° or more",
            aug.start.jitter_deg.to_string(),
        ));
    }
    if aug.start.frame == StartFrame::Anchor
        && (anchor == Frame::Base || aug.start.region.is_some())
    {
        let found = if anchor == Frame::Base {
            "a skill anchored to `base`"
        } else {
            "a start `region` as well"
        };
        return Err(Error::invalid(
            field_location(path, text, &start_at, "frame"),
            "`anchor` only with an object anchor and no start `region`",
            found,
        ));
    }
    let region = match &aug.start.region {
        Some(region) => Some(check_box(
            path,
            text,
            &[
                Step::Key("augmentation"),
                Step::Key("start"),
                Step::Key("region"),
            ],
            region,
        )?),
        None => None,
    };
    // Slots without a skill-wide range must get one from every demo; checked per demo.
    let ranges = objects
        .iter()
        .map(|slot| skill_ranges.get(&slot.name).copied())
        .collect();
    Ok(AugmentationSettings {
        count: aug.count,
        ranges,
        start: StartSettings {
            jitter_m: aug.start.jitter_m,
            jitter_rad: aug.start.jitter_deg.to_radians(),
            region,
            frame: aug.start.frame,
        },
        max_attempts: aug.max_attempts,
    })
}

pub(super) fn resolve_ranges(
    path: &Path,
    text: &str,
    at: &[Step<'_>],
    ranges: &BTreeMap<String, RangeFile>,
    objects: &[ObjectSlot],
) -> Result<BTreeMap<String, PoseRange>, Error> {
    let mut out = BTreeMap::new();
    for (name, range) in ranges {
        if !objects.iter().any(|o| &o.name == name) {
            let names: Vec<&str> = objects.iter().map(|o| o.name.as_str()).collect();
            return Err(Error::invalid(
                field_location(path, text, at, name),
                format!("a declared object ({})", names.join(", ")),
                format!("`{name}`"),
            ));
        }
        let mut here = at.to_vec();
        here.push(Step::Key(name));
        for (axis, value) in [
            ("x", range.x),
            ("y", range.y),
            ("z", range.z),
            ("yaw_deg", range.yaw_deg),
        ] {
            check_range(path, text, &here, axis, value)?;
        }
        if let Some(symmetry) = range.symmetry_deg {
            check_positive(
                || field_location(path, text, &here, "symmetry_deg"),
                symmetry,
                "a positive angle in degrees",
            )?;
        }
        out.insert(
            name.clone(),
            PoseRange {
                x: range.x,
                y: range.y,
                z: range.z,
                yaw_rad: range.yaw_deg.map(f64::to_radians),
                symmetry_rad: range.symmetry_deg.map(f64::to_radians),
            },
        );
    }
    Ok(out)
}
