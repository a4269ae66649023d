//! One-shot operator commands: a nav request, a status read, map edits.
//! Each opens a session, asks, prints, and returns the exit code.

use clap::{Args, Subcommand};
use rrtqx_common::geometry::{Obstacle, Vec3};
use rrtqx_common::keys::Role;
use rrtqx_common::link::{Link, LinkArgs, LinkError, Qos};
use rrtqx_common::map_edit::{self, Held};
use rrtqx_common::msg::{MapEdit, MapQuery, MapSnapshot, NavReply, NavRequest, NavStatus};
use rrtqx_common::scenario::Scenario;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

pub const EXIT_REFUSED: i32 = 1;
pub const EXIT_BAD_INPUT: i32 = 2;
pub const EXIT_UNREACHABLE: i32 = 4;

#[derive(Args, Debug, Clone)]
pub struct Common {
    /// How long to wait for the vehicle to answer (ms).
    #[arg(long, value_name = "MS", default_value_t = 3000)]
    pub timeout_ms: u64,
    #[command(flatten)]
    pub link: LinkArgs,
}

impl Common {
    fn timeout(&self) -> Duration {
        Duration::from_millis(self.timeout_ms)
    }
}

#[derive(Subcommand, Debug)]
pub enum MapAction {
    /// List the map as the vehicle holds it.
    Ls {
        /// Print the map as one JSON object (arena, radius, inflation,
        /// obstacles, tracked) instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        common: Common,
    },
    /// Add (or replace) an obstacle.
    Add {
        /// The obstacle's id; an existing operator obstacle of that id is
        /// replaced.
        id: String,
        /// box | sphere | cylinder (vertical axis)
        #[arg(long)]
        kind: String,
        /// Centre in the ENU world frame (m).
        #[arg(
            long,
            required = true,
            num_args = 3,
            value_names = ["X", "Y", "Z"],
            allow_negative_numbers = true
        )]
        center: Vec<f64>,
        /// Half extents of a box (m).
        #[arg(long, num_args = 3, value_names = ["HX", "HY", "HZ"], allow_negative_numbers = true)]
        half_extents: Option<Vec<f64>>,
        /// Radius of a sphere or cylinder (m).
        #[arg(long, allow_negative_numbers = true)]
        radius: Option<f64>,
        /// Half height of a cylinder (m).
        #[arg(long, allow_negative_numbers = true)]
        half_height: Option<f64>,
        #[command(flatten)]
        common: Common,
    },
    /// Remove an obstacle.
    Rm {
        id: String,
        #[command(flatten)]
        common: Common,
    },
    /// Move an obstacle's centre to (X, Y, Z).
    Mv {
        /// The obstacle's id.
        id: String,
        /// New centre, ENU world frame (m).
        #[arg(allow_negative_numbers = true)]
        x: f64,
        #[arg(allow_negative_numbers = true)]
        y: f64,
        #[arg(allow_negative_numbers = true)]
        z: f64,
        #[command(flatten)]
        common: Common,
    },
    /// Add every obstacle of a scenario or map file.
    Load {
        file: PathBuf,
        #[command(flatten)]
        common: Common,
    },
}

fn open(link: &LinkArgs) -> Result<Link, i32> {
    match Link::open(link) {
        Ok(l) => Ok(l),
        Err(LinkError::VehicleId(e)) => {
            eprintln!("rrtqx-ground: {e}");
            Err(EXIT_BAD_INPUT)
        }
        Err(e) => {
            eprintln!("rrtqx-ground: {e}");
            Err(EXIT_BAD_INPUT)
        }
    }
}

fn unreachable(id: &str) -> i32 {
    eprintln!("no vehicle {id} reachable");
    EXIT_UNREACHABLE
}

/// What is wrong with a request before it is sent (a number that is not
/// one, an altitude below the vehicle).
fn bad_request(req: &NavRequest) -> Option<String> {
    match req {
        NavRequest::Goto { position } if !position.iter().all(|v| v.is_finite()) => {
            Some(format!("goto: every coordinate must be a finite number, got {position:?}"))
        }
        NavRequest::Takeoff { altitude: Some(a) } if !(a.is_finite() && *a > 0.0) => {
            Some(format!("takeoff: --alt must be a positive number of metres, got {a}"))
        }
        _ => None,
    }
}

/// Send a nav request and print the answer.
pub fn nav(common: &Common, req: NavRequest) -> i32 {
    if let Some(why) = bad_request(&req) {
        eprintln!("rrtqx-ground {why}");
        return EXIT_BAD_INPUT;
    }
    let link = match open(&common.link) {
        Ok(l) => l,
        Err(code) => return code,
    };
    let _alive = link.declare_alive(Role::Ground);
    let code = match ask(&link, &req, common.timeout()) {
        Ok(NavReply::Accepted) => {
            println!("accepted");
            0
        }
        Ok(NavReply::Rejected { reason, detail }) => {
            println!("rejected: {}: {detail}", reason.as_str());
            EXIT_REFUSED
        }
        Err(LinkError::NoReply { .. }) => unreachable(link.keys().vehicle_id()),
        Err(e) => {
            eprintln!("rrtqx-ground: {e}");
            EXIT_UNREACHABLE
        }
    };
    let _ = link.close();
    code
}

pub fn ask(link: &Link, req: &NavRequest, timeout: Duration) -> Result<NavReply, LinkError> {
    link.query::<NavRequest, NavReply>(&link.keys().nav(), req, timeout)
}

/// The status JSON of the contract.
pub fn status_json(vehicle_id: &str, s: &NavStatus) -> serde_json::Value {
    serde_json::json!({
        "vehicle_id": vehicle_id,
        "mode": s.mode.as_str(),
        "position": s.position,
        "velocity": s.velocity,
        "goal": s.goal,
        "waypoint_index": s.waypoint_index,
        "path_cost": s.path_cost,
        "health": {
            "vehicle_link": s.health.vehicle_link,
            "ground_link": s.health.ground_link,
            "blocked": s.health.blocked,
            "learning_fallback": s.health.learning_fallback,
            "vehicle_lost": s.health.vehicle_lost,
            "armed": s.health.armed,
            "message": s.health.message,
        },
    })
}

fn status_line(s: &NavStatus) -> String {
    let p = s.position;
    let goal =
        s.goal.map_or("-".to_string(), |g| format!("({:.2}, {:.2}, {:.2})", g[0], g[1], g[2]));
    let mut flags = Vec::new();
    if s.health.blocked {
        flags.push("BLOCKED");
    }
    if s.health.vehicle_lost {
        flags.push("VEHICLE LOST");
    }
    if s.health.learning_fallback {
        flags.push("learning fallback");
    }
    format!(
        "{:<16} p=({:.2}, {:.2}, {:.2}) goal={goal} wp={} cost={} {} {}",
        s.mode.as_str(),
        p[0],
        p[1],
        p[2],
        s.waypoint_index,
        s.path_cost.map_or("-".into(), |c| format!("{c:.2}")),
        flags.join(" "),
        s.health.message
    )
}

fn status_channel(
    link: &Link,
) -> Result<(mpsc::Receiver<NavStatus>, rrtqx_common::link::Subscription), LinkError> {
    let (tx, rx) = mpsc::sync_channel::<NavStatus>(16);
    let sub = link.subscribe::<NavStatus, _>(&link.keys().status(), move |s| {
        let _ = tx.try_send(s);
    })?;
    Ok((rx, sub))
}

pub fn status(common: &Common, json: bool) -> i32 {
    let link = match open(&common.link) {
        Ok(l) => l,
        Err(code) => return code,
    };
    let Ok((rx, _sub)) = status_channel(&link) else {
        return unreachable(link.keys().vehicle_id());
    };
    match rx.recv_timeout(common.timeout()) {
        Ok(s) => {
            if json {
                println!("{}", status_json(link.keys().vehicle_id(), &s));
            } else {
                println!("{}", status_line(&s));
            }
            0
        }
        Err(_) => unreachable(link.keys().vehicle_id()),
    }
}

pub fn watch(common: &Common, json: bool) -> i32 {
    let link = match open(&common.link) {
        Ok(l) => l,
        Err(code) => return code,
    };
    // A watching operator is the ground's presence: air's ground failsafe
    // sees this token go when the watch ends or dies.
    let _alive = link.declare_alive(Role::Ground);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
    let Ok((rx, _sub)) = status_channel(&link) else {
        return unreachable(link.keys().vehicle_id());
    };
    let mut silent = Duration::ZERO;
    while !stop.load(Ordering::SeqCst) {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(s) => {
                silent = Duration::ZERO;
                if json {
                    println!("{}", status_json(link.keys().vehicle_id(), &s));
                } else {
                    println!("{}", status_line(&s));
                }
            }
            Err(_) => {
                silent += Duration::from_millis(200);
                if silent >= common.timeout() && silent.as_millis() % 5000 < 200 {
                    eprintln!("no status from vehicle {} (waiting)", link.keys().vehicle_id());
                }
            }
        }
    }
    0
}

fn obstacle_from_flags(
    id: &str,
    kind: &str,
    center: &[f64],
    half_extents: Option<&[f64]>,
    radius: Option<f64>,
    half_height: Option<f64>,
) -> Result<Obstacle, String> {
    let spec = rrtqx_common::scenario::ObstacleSpec {
        id: id.to_string(),
        kind: kind.to_string(),
        center: [center[0], center[1], center[2]],
        half_extents: half_extents.map(|h| [h[0], h[1], h[2]]),
        radius,
        half_height,
        velocity: None,
    };
    spec.to_obstacle().map_err(|(field, reason)| format!("{field}: {reason}"))
}

fn snapshot(link: &Link, timeout: Duration) -> Result<MapSnapshot, LinkError> {
    link.query::<MapQuery, MapSnapshot>(&link.keys().map_state(), &MapQuery, timeout)
}

/// Publish edits, then read the map back until it shows `applied` or the
/// timeout: an edit the vehicle refused is reported, not assumed.
fn edit(
    common: &Common,
    (edits, loading): (Vec<MapEdit>, bool),
    applied: impl Fn(&MapSnapshot) -> bool,
) -> i32 {
    let link = match open(&common.link) {
        Ok(l) => l,
        Err(code) => return code,
    };
    // The vehicle must be there before a fire-and-forget edit is sent, and
    // an edit its map would refuse is refused here, with the reason.
    let held_now = match snapshot(&link, common.timeout()) {
        Ok(s) => s,
        Err(LinkError::NoReply { .. }) => return unreachable(link.keys().vehicle_id()),
        Err(e) => {
            eprintln!("rrtqx-ground: reading the vehicle's map: {e}");
            return EXIT_UNREACHABLE;
        }
    };
    let held = |id: &str| {
        if held_now.tracked.iter().any(|o| o.id == id) {
            Held::Tracked
        } else if held_now.obstacles.iter().any(|o| o.id == id) {
            Held::Editable
        } else {
            Held::Nothing
        }
    };
    // Loading a file: its tracked obstacles are the tracker's, and already
    // there; the rest are sent.
    let edits: Vec<MapEdit> = if loading {
        edits
            .into_iter()
            .filter(|e| match e {
                MapEdit::Upsert(o) if held(&o.id) == Held::Tracked => {
                    println!("skipped: '{}' is a tracked obstacle (the tracker owns it)", o.id);
                    false
                }
                _ => true,
            })
            .collect()
    } else {
        edits
    };
    if let Some(why) = edits.iter().find_map(|e| map_edit::refusal(e, &held_now.arena, &held)) {
        println!("rejected: {why}");
        let _ = link.close();
        return EXIT_REFUSED;
    }
    let Ok(publisher) = link.publisher::<MapEdit>(&link.keys().map_edit(), Qos::Command) else {
        return unreachable(link.keys().vehicle_id());
    };
    for e in &edits {
        if let Err(e) = publisher.put(e) {
            eprintln!("rrtqx-ground: {e}");
            return EXIT_UNREACHABLE;
        }
    }
    let deadline = std::time::Instant::now() + common.timeout();
    while std::time::Instant::now() < deadline {
        if let Ok(s) = snapshot(&link, Duration::from_millis(500)) {
            if applied(&s) {
                println!("applied");
                let _ = link.close();
                return 0;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    println!("rejected: the vehicle did not apply the edit (static or tracked obstacle, or outside the arena: see its log)");
    EXIT_REFUSED
}

fn has(s: &MapSnapshot, id: &str) -> Option<Obstacle> {
    s.obstacles.iter().chain(&s.tracked).find(|o| o.id == id).cloned()
}

pub fn map(action: MapAction) -> i32 {
    match action {
        MapAction::Ls { json, common } => {
            let link = match open(&common.link) {
                Ok(l) => l,
                Err(code) => return code,
            };
            match snapshot(&link, common.timeout()) {
                Ok(s) => {
                    if json {
                        let spec =
                            |o: &Obstacle| rrtqx_common::scenario::ObstacleSpec::from_obstacle(o);
                        let v = serde_json::json!({
                            "arena": s.arena,
                            "vehicle_radius_m": s.vehicle_radius_m,
                            "inflation_m": s.inflation_m,
                            "obstacles": s.obstacles.iter().map(spec).collect::<Vec<_>>(),
                            "tracked": s.tracked.iter().map(spec).collect::<Vec<_>>(),
                        });
                        println!("{v}");
                    } else {
                        println!(
                            "inflation {:.3} m (radius {:.3} m)",
                            s.inflation_m, s.vehicle_radius_m
                        );
                        for (o, tag) in s
                            .obstacles
                            .iter()
                            .map(|o| (o, ""))
                            .chain(s.tracked.iter().map(|o| (o, " tracked")))
                        {
                            println!(
                                "{:<12} {:<8} ({:.2}, {:.2}, {:.2}){tag}",
                                o.id,
                                o.shape.kind(),
                                o.center[0],
                                o.center[1],
                                o.center[2]
                            );
                        }
                    }
                    0
                }
                Err(_) => unreachable(link.keys().vehicle_id()),
            }
        }
        MapAction::Add { id, kind, center, half_extents, radius, half_height, common } => {
            let o = match obstacle_from_flags(
                &id,
                &kind,
                &center,
                half_extents.as_deref(),
                radius,
                half_height,
            ) {
                Ok(o) => o,
                Err(e) => {
                    eprintln!("rrtqx-ground: map add {id}: {e}");
                    return EXIT_BAD_INPUT;
                }
            };
            let want = o.clone();
            edit(&common, (vec![MapEdit::Upsert(o)], false), move |s| {
                has(s, &want.id).as_ref() == Some(&want)
            })
        }
        MapAction::Rm { id, common } => {
            let gone = id.clone();
            edit(&common, (vec![MapEdit::Remove { id }], false), move |s| has(s, &gone).is_none())
        }
        MapAction::Mv { id, x, y, z, common } => {
            if ![x, y, z].iter().all(|v| v.is_finite()) {
                eprintln!("rrtqx-ground: map mv {id}: the centre must be finite");
                return EXIT_BAD_INPUT;
            }
            // Moving needs the obstacle's shape: read it first.
            let link = match open(&common.link) {
                Ok(l) => l,
                Err(code) => return code,
            };
            let current = match snapshot(&link, common.timeout()) {
                Ok(s) => has(&s, &id),
                Err(_) => return unreachable(link.keys().vehicle_id()),
            };
            let _ = link.close();
            let Some(mut o) = current else {
                println!("rejected: no obstacle '{id}'");
                return EXIT_REFUSED;
            };
            o.center = Vec3::new(x, y, z).into();
            let want = o.center;
            edit(&common, (vec![MapEdit::Upsert(o)], false), move |s| {
                has(s, &id).is_some_and(|o| o.center == want)
            })
        }
        MapAction::Load { file, common } => {
            let scenario = match Scenario::load(&file) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("rrtqx-ground: {e}");
                    return EXIT_BAD_INPUT;
                }
            };
            let ids: Vec<String> = scenario.obstacles.iter().map(|o| o.id.clone()).collect();
            let edits = scenario.obstacles.into_iter().map(MapEdit::Upsert).collect();
            edit(&common, (edits, true), move |s| ids.iter().all(|id| has(s, id).is_some()))
        }
    }
}
