//! Who may say what: the access-control list of the secure profile, as
//! Zenoh's own `access_control` configuration (no rrtqx-made checks).
//!
//! Every process enforces the same list on what reaches it (ingress): a
//! remote is known by its certificate's common name (TLS with mutual
//! authentication) or by its user name (user/password authentication), and
//! its role decides what it may publish, ask, answer and declare alive:
//!
//! | role | may publish | may ask | may answer | liveliness |
//! |---|---|---|---|---|
//! | ground | `map/edit`, `pace` | `nav`, `map/state`, `tree` | — | `alive/ground` |
//! | air | set-points, `vehicle/command`, telemetry, `vehicle/state` (MAVLink relay) | — | `nav`, `map/state`, `tree` | `alive/air` |
//! | sim | `vehicle/state`, `map/tracked` | — | — | `alive/sim` |
//!
//! The three roles may subscribe to anything under `rrtqx/`, and each
//! process sends anything to them (egress). Anyone else matches no subject
//! and gets the default, deny: it can neither command nor read.
//!
//! With user/password, Zenoh knows the user only on the side that accepted
//! the connection (the listener checks the connecting peer's password; the
//! peer that connected learns no name: zenoh#2578). So the secure profile
//! is a star: only air listens, and ground and the vehicle (the sim, or a
//! mocap bridge in its role) connect to it. Air then names every peer by
//! its password, and the list air enforces is the table above. The sim
//! listens nowhere: its one link is the one it opened to air, whose peer
//! it knows only as "a peer that accepted our password", and gets air's
//! rights. Ground, which only connects, grants its peers air's and sim's
//! rights (it hears telemetry from them). TLS names both ends of every
//! link in either direction.

use crate::keys::Role;
use serde_json::{json, Value};

/// How a remote peer is named in the list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Identity {
    /// TLS: the common name of the peer's certificate is its role.
    CertCommonName,
    /// user/password: the user name is its role.
    Username,
}

/// Ingress message kinds a role may send, with the key suffixes (under
/// `rrtqx/<any vehicle>/`) it may send them on.
fn writes(role: Role) -> Vec<(&'static str, Vec<&'static str>)> {
    match role {
        Role::Ground => vec![
            ("put", vec!["map/edit", "pace"]),
            ("query", vec!["nav", "map/state", "tree"]),
            ("liveliness_token", vec!["alive/ground"]),
        ],
        Role::Air => vec![
            (
                "put",
                vec![
                    "vehicle/setpoint",
                    "vehicle/command",
                    // A MAVLink vehicle's states, relayed for the ground.
                    "vehicle/state",
                    "status",
                    "plan",
                    "tree",
                    "learning",
                    "learning/weights",
                    "map/state",
                ],
            ),
            ("declare_queryable", vec!["nav", "map/state", "tree"]),
            ("reply", vec!["nav", "map/state", "tree"]),
            ("liveliness_token", vec!["alive/air"]),
        ],
        Role::Sim => vec![
            ("put", vec!["vehicle/state", "map/tracked"]),
            ("liveliness_token", vec!["alive/sim"]),
        ],
    }
}

const ROLES: [Role; 3] = [Role::Ground, Role::Air, Role::Sim];

/// Every Zenoh ACL message kind.
const ALL_MESSAGES: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// The subjects a process of role `on` can tell apart, and the subject id
/// each role it hears from is known by there.
fn subjects(by: Identity, on: Role) -> (Vec<Value>, Vec<(Role, &'static str)>) {
    let named = |roles: &[Role], key: &str| -> (Vec<Value>, Vec<(Role, &'static str)>) {
        let subjects = roles.iter().map(|r| json!({ "id": r.as_str(), key: [r.as_str()] }));
        (subjects.collect(), roles.iter().map(|r| (*r, r.as_str())).collect())
    };
    match (by, on) {
        (Identity::CertCommonName, _) => named(&ROLES, "cert_common_names"),
        // Ground and the sim connect in: both named.
        (Identity::Username, Role::Air) => named(&[Role::Ground, Role::Sim], "usernames"),
        // Its one link, to air, names no one.
        (Identity::Username, Role::Sim) => {
            (vec![json!({ "id": "peer" })], vec![(Role::Air, "peer")])
        }
        (Identity::Username, Role::Ground) => {
            (vec![json!({ "id": "peer" })], vec![(Role::Air, "peer"), (Role::Sim, "peer")])
        }
    }
}

/// The `access_control` section of the Zenoh configuration of a process of
/// role `on`.
pub fn access_control(by: Identity, on: Role) -> Value {
    let mut rules = vec![
        json!({
            "id": "read",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": ["rrtqx/**"],
        }),
        json!({
            "id": "send",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ALL_MESSAGES,
            "key_exprs": ["rrtqx/**"],
        }),
    ];
    let (subjects, names) = subjects(by, on);
    let mut everyone: Vec<&str> = names.iter().map(|(_, id)| *id).collect();
    everyone.dedup();
    let mut policies = vec![json!({ "rules": ["read", "send"], "subjects": everyone })];
    for (role, subject) in names {
        let name = role.as_str();
        let mut ids = Vec::new();
        for (message, suffixes) in writes(role) {
            let id = format!("{name}-{message}");
            let keys: Vec<String> = suffixes.iter().map(|s| format!("rrtqx/*/{s}")).collect();
            rules.push(json!({
                "id": id,
                "permission": "allow",
                "flows": ["ingress"],
                "messages": [message],
                "key_exprs": keys,
            }));
            ids.push(id);
        }
        policies.push(json!({ "rules": ids, "subjects": [subject] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Whether a role may put on a key suffix (e.g. `"vehicle/state"`), as the
/// list says; for tests and for the docs.
pub fn may_put(role: Role, suffix: &str) -> bool {
    writes(role).iter().any(|(m, keys)| *m == "put" && keys.contains(&suffix))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_accepts_the_list() {
        for by in [Identity::CertCommonName, Identity::Username] {
            for on in ROLES {
                let mut c = zenoh::Config::default();
                c.insert_json5("access_control", &access_control(by, on).to_string()).unwrap();
                assert_eq!(c.get_json("access_control/default_permission").unwrap(), "\"deny\"");
            }
        }
    }

    /// A subject without a name matches every peer, ground too, and Zenoh
    /// allows what any matching subject may: on air, where the controller
    /// listens, every subject must carry a name, or the ground's password
    /// would publish vehicle states.
    #[test]
    fn air_names_every_peer_it_takes_orders_or_states_from() {
        for by in [Identity::CertCommonName, Identity::Username] {
            let list = access_control(by, Role::Air);
            for subject in list["subjects"].as_array().unwrap() {
                let names = subject.as_object().unwrap().len() - 1;
                assert_eq!(names, 1, "{by:?}: an unnamed subject on air: {subject}");
            }
            for policy in list["policies"].as_array().unwrap() {
                let rules = policy["rules"].as_array().unwrap();
                if rules.iter().any(|r| r == "sim-put") {
                    assert_eq!(policy["subjects"], json!(["sim"]), "{by:?}: {policy}");
                }
                if rules.iter().any(|r| r == "ground-query") {
                    assert_eq!(policy["subjects"], json!(["ground"]), "{by:?}: {policy}");
                }
            }
        }
    }

    #[test]
    fn only_the_sim_and_the_relay_publish_states_and_only_ground_edits_the_map() {
        assert!(may_put(Role::Sim, "vehicle/state"));
        assert!(!may_put(Role::Ground, "vehicle/state"));
        assert!(may_put(Role::Ground, "map/edit"));
        assert!(!may_put(Role::Air, "map/edit"));
        assert!(!may_put(Role::Sim, "map/edit"));
        assert!(!may_put(Role::Ground, "vehicle/setpoint"));
        assert!(!may_put(Role::Sim, "vehicle/command"));
        assert!(may_put(Role::Air, "vehicle/command"));
    }

    #[test]
    fn each_role_declares_only_its_own_token() {
        for role in ROLES {
            for other in ROLES {
                let token = format!("alive/{}", other.as_str());
                let may = writes(role)
                    .iter()
                    .any(|(m, keys)| *m == "liveliness_token" && keys.contains(&token.as_str()));
                assert_eq!(may, role == other, "{role:?} declaring {token}");
            }
        }
    }
}
