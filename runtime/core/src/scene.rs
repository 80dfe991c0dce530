use std::fmt;

use crate::ObjectPose;

/// The id of an object in a scene, e.g. `red` for the red cube or `drawer`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ObjectId(pub String);

impl fmt::Display for ObjectId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(&self.0)
    }
}

/// One object the robot knows of.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// Its id, unique in the scene.
    pub id: ObjectId,
    /// Its type, matched against skill parameter types (`cube`, `drawer`, `battery`).
    pub kind: String,
    /// Where it is, in the robot base frame.
    pub pose: ObjectPose,
}

/// A snapshot of the objects around the robot at one instant.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    /// The objects, in perception's order.
    pub objects: Vec<SceneObject>,
}

impl Scene {
    /// The object with this id.
    pub fn find(&self, id: &str) -> Option<&SceneObject> {
        self.objects.iter().find(|object| object.id.0 == id)
    }

    /// Every object of this type.
    pub fn of_kind<'a>(&'a self, kind: &'a str) -> impl Iterator<Item = &'a SceneObject> + 'a {
        self.objects
            .iter()
            .filter(move |object| object.kind == kind)
    }
}

/// A scene written down by hand (`scenes/*.yaml`): what perception would report, plus the
/// symbolic facts that hold at the start (for the planner; default `hand_empty`).
///
/// ```yaml
/// facts: [hand_empty]
/// objects:
///   - {id: red, type: cube, x: 0.35, y: 0.05, z: 0.02, yaw_deg: 30}
///   - {id: drawer, type: drawer, x: 0.62, y: 0.0, z: 0.12, yaw_deg: 180}
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SceneFile {
    /// The objects.
    pub scene: Scene,
    /// Facts true before anything runs.
    pub facts: Vec<String>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFileRaw {
    #[serde(default = "default_facts")]
    facts: Vec<String>,
    objects: Vec<SceneObjectRaw>,
}

fn default_facts() -> Vec<String> {
    vec!["hand_empty".to_string()]
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneObjectRaw {
    id: String,
    #[serde(rename = "type")]
    kind: String,
    x: f64,
    y: f64,
    z: f64,
    #[serde(default)]
    yaw_deg: f64,
}

impl SceneFile {
    /// Reads and checks a scene file: ids unique and non-empty, poses finite.
    pub fn load(path: &std::path::Path) -> Result<SceneFile, crate::Error> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| crate::Error::io(path, "cannot read the scene file", source))?;
        SceneFile::parse(path, &text)
    }

    /// Parses scene YAML; `path` is used in errors only.
    pub fn parse(path: &std::path::Path, text: &str) -> Result<SceneFile, crate::Error> {
        let raw: SceneFileRaw = serde_yaml::from_str(text).map_err(|e| crate::Error::Parse {
            location: crate::Location {
                path: path.to_path_buf(),
                line: e.location().map(|l| l.line()),
                field: None,
            },
            message: e.to_string(),
        })?;
        let mut objects: Vec<SceneObject> = Vec::with_capacity(raw.objects.len());
        for (index, object) in raw.objects.into_iter().enumerate() {
            let field = format!("objects[{index}]");
            let line = crate::yaml_lines::line_of(
                text,
                &[
                    crate::yaml_lines::Step::Key("objects"),
                    crate::yaml_lines::Step::Index(index),
                ],
            );
            let at = || crate::Location::at(path, line, field.clone());
            if object.id.trim().is_empty() {
                return Err(crate::Error::invalid(at(), "a non-empty id", "``"));
            }
            if objects.iter().any(|o| o.id.0 == object.id) {
                return Err(crate::Error::invalid(
                    at(),
                    "ids unique in the scene",
                    format!("`{}` a second time", object.id),
                ));
            }
            let values = [object.x, object.y, object.z, object.yaw_deg];
            if values.iter().any(|v| !v.is_finite()) {
                return Err(crate::Error::invalid(
                    at(),
                    "finite x, y, z and yaw_deg",
                    format!("{values:?}"),
                ));
            }
            objects.push(SceneObject {
                id: ObjectId(object.id),
                kind: object.kind,
                pose: ObjectPose {
                    position: [object.x, object.y, object.z],
                    yaw_rad: object.yaw_deg.to_radians(),
                },
            });
        }
        Ok(SceneFile {
            scene: Scene { objects },
            facts: raw.facts,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_files_name_the_line_and_what_is_wrong() {
        let path = std::path::Path::new("scenes/bad.yaml");
        let ok = SceneFile::parse(
            path,
            "objects:\n  - {id: red, type: cube, x: 0.3, y: 0, z: 0.02}\n",
        )
        .unwrap();
        assert_eq!(ok.facts, ["hand_empty"]);
        assert_eq!(ok.scene.objects[0].pose.yaw_rad, 0.0);

        let twice = "objects:\n  - {id: red, type: cube, x: 0.3, y: 0, z: 0}\n  - {id: red, type: cube, x: 0.4, y: 0, z: 0}\n";
        let error = SceneFile::parse(path, twice).unwrap_err().to_string();
        assert!(
            error.starts_with("scenes/bad.yaml:3: `objects[1]`"),
            "{error}"
        );
        assert!(error.contains("`red` a second time"), "{error}");

        let nan = "objects:\n  - {id: red, type: cube, x: .nan, y: 0, z: 0}\n";
        let error = SceneFile::parse(path, nan).unwrap_err().to_string();
        assert!(error.contains("finite x, y, z"), "{error}");

        let unknown = "objects:\n  - {id: red, kind: cube, x: 0, y: 0, z: 0}\n";
        let error = SceneFile::parse(path, unknown).unwrap_err().to_string();
        assert!(error.starts_with("scenes/bad.yaml:2"), "{error}");
        assert!(error.contains("kind"), "{error}");
    }
}
