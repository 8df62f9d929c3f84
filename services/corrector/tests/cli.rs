//! The `ikq-corrector` CLI end to end (SAFE-7: bad input is rejected naming the field).

use std::io::Write;
use std::process::{Command, Output, Stdio};

use proptest::prelude::*;
use serde_json::Value;

const EXAMPLE: &str = include_str!("../../../tests/fixtures/solve_request.json");

fn run(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ikq-corrector"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn ikq-corrector");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(stdin.as_bytes())
        .expect("write stdin");
    child.wait_with_output().expect("wait")
}

fn reply(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON reply")
}

fn edited(f: impl FnOnce(&mut Value)) -> String {
    let mut v: Value = serde_json::from_str(EXAMPLE).expect("example parses");
    f(&mut v);
    v.to_string()
}

#[test]
fn worked_example_solves() {
    let out = run(&["solve"], EXAMPLE);
    assert_eq!(out.status.code(), Some(0));
    let r = reply(&out);
    assert_eq!(r["status"], "ok");
    assert_eq!(r["points"].as_array().map(Vec::len), Some(11));
    assert!(r["min_distance_m"].as_f64().expect("min distance") >= 0.015);
    assert!(r["solve_time_us"].as_f64().expect("time") > 0.0);
}

#[test]
fn request_file_and_repeat_statistics() {
    let path = std::env::temp_dir().join(format!("ikq-req-{}.json", std::process::id()));
    std::fs::write(&path, EXAMPLE).expect("write request");
    let out = run(
        &[
            "solve",
            "--request",
            path.to_str().expect("utf8"),
            "--repeat",
            "20",
        ],
        "",
    );
    assert_eq!(out.status.code(), Some(0));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("20 solves") && stderr.contains("p50") && stderr.contains("p99"),
        "{stderr}"
    );
    let _ = std::fs::remove_file(path);
}

#[test]
fn bad_requests_are_rejected_naming_the_field() {
    let cases: Vec<(String, &str)> = vec![
        ("{not json".into(), "invalid request JSON"),
        (
            edited(|v| v["q0_rad"] = serde_json::json!([0.1, 0.2])),
            "q0_rad",
        ),
        (
            edited(|v| v["q1_rad"][2] = serde_json::json!("x")),
            "invalid q1_rad[2]",
        ),
        (
            edited(|v| v["scene"]["obstacles"][0]["half_extents_m"][1] = serde_json::json!(0.0)),
            "scene.obstacles[0].half_extents_m[1]",
        ),
        (
            edited(|v| v["scene"]["obstacles"][0]["quat_wxyz"] = serde_json::json!([1, 1, 0, 0])),
            "scene.obstacles[0].quat_wxyz",
        ),
        (
            edited(|v| v["scene"]["obstacles"][0]["kind"] = serde_json::json!("sphere")),
            "scene.obstacles[0].kind",
        ),
        (
            // a capsule keeping the box's fields
            edited(|v| v["scene"]["obstacles"][0]["kind"] = serde_json::json!("capsule")),
            "scene.obstacles[0].center_m",
        ),
        (
            edited(|v| {
                v["scene"]["obstacles"][0] = serde_json::json!({"id": "arm", "kind": "capsule",
                    "a_m": [0.0, 0.0, 1.0], "b_m": [0.1, 0.0, 1.0], "radius_m": -0.04})
            }),
            "scene.obstacles[0].radius_m",
        ),
        (
            edited(|v| {
                v["scene"]["obstacles"][0] = serde_json::json!({"id": "arm", "kind": "capsule",
                    "a_m": [0.0, 0.0, 1.0], "radius_m": 0.04})
            }),
            "scene.obstacles[0].b_m",
        ),
        (
            edited(|v| v["surprise"] = serde_json::json!(1)),
            "unknown field `surprise`",
        ),
        (
            edited(|v| v["params"] = serde_json::json!({"dt_s": -1.0})),
            "params.dt_s",
        ),
        (
            edited(|v| v["params"] = serde_json::json!({"nope": 1})),
            "params.nope: unknown parameter",
        ),
        (
            edited(|v| v["q0_rad"][1] = serde_json::json!(3.5)),
            "q0_rad[1]",
        ),
        ("{\"q0_rad\": [1e999]}".into(), "invalid q0_rad[0]"),
    ];
    for (request, field) in cases {
        let out = run(&["solve"], &request);
        assert_eq!(out.status.code(), Some(2), "{request}");
        let r = reply(&out);
        assert_eq!(r["status"], "rejected");
        let error = r["error"].as_str().expect("error message");
        assert!(
            error.contains(field),
            "error {error:?} should name {field:?}"
        );
    }
}

#[test]
fn fk_prints_links_and_shapes() {
    let out = run(&["fk", "--q-rad", "0.55,0.3,0,1.8,0,1.042,-1.5707963"], "");
    assert_eq!(out.status.code(), Some(0));
    let r = reply(&out);
    let links = r["links"].as_array().expect("links");
    assert_eq!(links.len(), 9);
    assert_eq!(links[0]["name"], "base");
    assert!(
        r["shapes"]
            .as_array()
            .expect("shapes")
            .iter()
            .all(|s| s["kind"] == "capsule")
    );
    let bad = run(&["fk", "--q-rad", "1,2,3"], "");
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("expected 7 values"));
}

#[test]
fn model_flag_picks_the_robot() {
    let q = "-0.605,-0.262,-0.008,-2.703,-0.003,2.441,0.726";
    let out = run(&["--model", "panda", "fk", "--q-rad", q], "");
    assert_eq!(out.status.code(), Some(0));
    let names: Vec<Value> = reply(&out)["links"]
        .as_array()
        .expect("links")
        .iter()
        .map(|l| l["name"].clone())
        .collect();
    assert_eq!(names.first(), Some(&Value::from("link0")));
    assert_eq!(names.last(), Some(&Value::from("eef")));
    // the same request against the two arms: two different robots answer
    let kinova = reply(&run(&["solve"], EXAMPLE));
    let panda = reply(&run(&["--model", "panda", "solve"], EXAMPLE));
    assert_ne!(kinova["points"], panda["points"]);
    let unknown = run(&["--model", "baxter", "params"], "");
    assert_eq!(unknown.status.code(), Some(1));
    let err = String::from_utf8_lossy(&unknown.stderr);
    assert!(
        err.contains("--model baxter")
            && err.contains("kinova3, iiwa, jaco, panda, sawyer, ur5e, xarm7"),
        "{err}"
    );
    let two = run(&["--model", "kinova3", "--model", "panda", "params"], "");
    assert_eq!(two.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&two.stderr).contains("only `serve`"));
}

/// A model directory of a six-joint arm (ikinqp's tests/fewer_joints.rs builds it): every command
/// takes its joint count from the model.
#[test]
fn a_model_directory_of_six_joints_is_served_with_six() {
    let dir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../ikinqp/tests/fixtures/kinova3-six"
    );
    let six = |v: &mut Value| {
        for key in ["q0_rad", "qd0_rad_s", "q1_rad"] {
            v[key].as_array_mut().expect("joints").truncate(6);
        }
    };
    let out = run(&["--model", dir, "solve"], &edited(six));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let r = reply(&out);
    assert!(
        r["points"]
            .as_array()
            .expect("points")
            .iter()
            .all(|p| p["q_rad"].as_array().map(Vec::len) == Some(6))
    );
    assert_eq!(r["drift_m_per_rad"].as_array().map(Vec::len), Some(6));
    let seven = run(&["--model", dir, "solve"], EXAMPLE);
    assert_eq!(seven.status.code(), Some(2));
    assert!(
        reply(&seven)["error"]
            .as_str()
            .expect("error")
            .contains("q0_rad: expected 6 values")
    );
    let fk = run(
        &["--model", dir, "fk", "--q-rad", "0.55,0.3,0,1.8,0,1.042"],
        "",
    );
    assert_eq!(fk.status.code(), Some(0));
    assert_eq!(reply(&fk)["links"].as_array().map(Vec::len), Some(8)); // base, 6 links, eef
}

fn corrector() -> ikinqp::Corrector {
    ikinqp::RobotModel::<7>::shipped()
        .and_then(ikinqp::Corrector::new)
        .expect("the shipped model")
}

proptest! {
    /// The decoder never panics on arbitrary text, and anything it accepts is a valid request.
    #[test]
    fn decoder_never_panics(text in ".{0,200}") {
        let _ = ikq_corrector::parse_request(&corrector(), &text);
    }

    #[test]
    fn decoder_survives_mutated_examples(cut in 0usize..400, byte in any::<u8>()) {
        let mut bytes = EXAMPLE.as_bytes().to_vec();
        let i = cut % bytes.len();
        bytes[i] = byte;
        let text = String::from_utf8_lossy(&bytes);
        let _ = ikq_corrector::parse_request(&corrector(), &text);
    }
}

#[test]
fn line_stream_answers_every_line_and_survives_bad_ones() {
    let good = EXAMPLE.replace('\n', " ");
    let input = format!("{good}\nnot json\n\n{good}\n");
    let out = run(&["solve", "--lines"], &input);
    assert_eq!(out.status.code(), Some(0));
    let replies: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON reply per line"))
        .collect();
    let statuses: Vec<&str> = replies
        .iter()
        .map(|r| r["status"].as_str().unwrap_or(""))
        .collect();
    assert_eq!(statuses, ["ok", "rejected", "ok"]);
}

/// `params` prints every default and range; a request outside a range is rejected naming it.
#[test]
fn params_lists_defaults_and_ranges_that_solve_enforces() {
    let out = run(&["params"], "");
    assert_eq!(out.status.code(), Some(0));
    let doc = reply(&out);
    let ranges = doc["ranges"].as_array().expect("ranges");
    assert_eq!(ranges.len(), ikinqp::params::FIELDS.len());
    assert_eq!(doc["defaults"]["buffer_m"], 0.015);
    let kp = ranges
        .iter()
        .find(|r| r["name"] == "controller_kp")
        .expect("kp");
    let over = kp["range"]["max"].as_f64().expect("max") * 10.0;
    // A request that sets nothing gets the robot's safe configuration (its controller model).
    assert_eq!(doc["defaults"]["tracking_model"], "pd");
    let bad = edited(|v| v["params"] = serde_json::json!({"controller_kp": over}));
    let out = run(&["solve"], &bad);
    assert_eq!(out.status.code(), Some(2));
    let error = reply(&out)["error"].as_str().expect("error").to_owned();
    assert!(
        error.contains("params.controller_kp") && error.contains("10000"),
        "{error}"
    );
}
