//! Whether an operator's map edit may be applied: one rule for the
//! vehicle's map (air), the simulated world's truth (the sim) and the
//! operator's CLI (which refuses before it sends), so that the three never
//! disagree. Before it, the sim applied an edit air had refused (an obstacle
//! moved outside the arena), and the judge then measured against a world the
//! planner never saw.
//!
//! The rule: tracked obstacles are the tracker's, not the operator's, to
//! change or remove; an obstacle goes only where its centre is inside the
//! arena; only an obstacle that is there can be removed.

use crate::geometry::Arena;
use crate::msg::MapEdit;

/// What a map holds under an id.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Held {
    Nothing,
    /// A static (scenario) or operator obstacle: the operator's to edit.
    Editable,
    /// A tracked (moving) obstacle.
    Tracked,
}

/// Why `edit` may not be applied to a map over `arena` that holds `held(id)`
/// under each id; `None` when it may.
pub fn refusal(edit: &MapEdit, arena: &Arena, held: &dyn Fn(&str) -> Held) -> Option<String> {
    let tracked = |id: &str| format!("'{id}' is a tracked obstacle: the tracker owns it");
    match edit {
        MapEdit::Upsert(o) => {
            if held(&o.id) == Held::Tracked {
                Some(tracked(&o.id))
            } else if !arena.contains(&o.center_world(), 0.0) {
                Some(format!("'{}' is outside the arena", o.id))
            } else {
                None
            }
        }
        MapEdit::Remove { id } => match held(id) {
            Held::Nothing => Some(format!("no obstacle '{id}'")),
            Held::Tracked => Some(tracked(id)),
            Held::Editable => None,
        },
        MapEdit::Clear => None,
        // Clear, then each upsert: a tracked id or a centre outside refuses.
        MapEdit::Snapshot(all) => all.iter().find_map(|o| {
            let upsert = MapEdit::Upsert(o.clone());
            refusal(&upsert, arena, held)
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Obstacle, Shape, Vec3};

    fn arena() -> Arena {
        Arena { min: [0.0, 0.0, 0.0], max: [10.0, 10.0, 3.0] }
    }

    fn held(id: &str) -> Held {
        match id {
            "box" => Held::Editable,
            "ball" => Held::Tracked,
            _ => Held::Nothing,
        }
    }

    fn sphere(id: &str, x: f64) -> Obstacle {
        Obstacle::new(id, Shape::Sphere { radius: 0.3 }, Vec3::new(x, 5.0, 1.0))
    }

    #[test]
    fn each_refusal_has_its_reason() {
        let a = arena();
        assert_eq!(refusal(&MapEdit::Upsert(sphere("box", 5.0)), &a, &held), None);
        assert_eq!(refusal(&MapEdit::Upsert(sphere("new", 5.0)), &a, &held), None);
        let outside = refusal(&MapEdit::Upsert(sphere("box", 50.0)), &a, &held).unwrap();
        assert!(outside.contains("outside the arena"), "{outside}");
        let owned = refusal(&MapEdit::Upsert(sphere("ball", 5.0)), &a, &held).unwrap();
        assert!(owned.contains("tracked"), "{owned}");
        assert_eq!(refusal(&MapEdit::Remove { id: "box".into() }, &a, &held), None);
        let none = refusal(&MapEdit::Remove { id: "nosuch".into() }, &a, &held).unwrap();
        assert_eq!(none, "no obstacle 'nosuch'");
        assert!(refusal(&MapEdit::Remove { id: "ball".into() }, &a, &held).is_some());
        assert_eq!(refusal(&MapEdit::Clear, &a, &held), None);
        let all = vec![sphere("box", 5.0), sphere("far", 50.0)];
        assert!(refusal(&MapEdit::Snapshot(all), &a, &held).unwrap().contains("'far'"));
    }
}
