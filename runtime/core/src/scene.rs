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
