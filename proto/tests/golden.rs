//! Both languages agree on the wire: the Rust encoding of a fixed message equals the committed
//! bytes in `testdata/`, which the Python test decodes (python-sim/tests/test_proto.py).
//! `IKQ_BLESS=1 cargo test -p ikq-proto` rewrites the file after a deliberate schema change.

use ikq_proto::{CorrectionRequest, CorrectorParams, Message};

fn golden_request() -> CorrectionRequest {
    CorrectionRequest {
        world: "golden-world".into(),
        scene_version: 1_765_756_800_000_001,
        q0_rad: vec![0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.25],
        qd0_rad_s: vec![0.0, -0.1, 0.2, 0.0, 0.0, 0.0, 1e-3],
        q1_rad: vec![0.6, 0.3, 0.0, 1.8, 0.0, 1.042, -1.25],
        q_last_safe_rad: vec![],
        params: Some(CorrectorParams {
            buffer_m: Some(0.015),
            interpolate: Some(true),
            max_shrinks: Some(4),
            ..Default::default()
        }),
        robot: "panda".into(),
        eef_target: None,
    }
}

#[test]
fn correction_request_bytes_match_the_committed_golden_file() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/correction_request.binpb");
    let bytes = golden_request().encode_to_vec();
    if std::env::var_os("IKQ_BLESS").is_some() {
        std::fs::write(&path, &bytes).expect("write golden file");
    }
    let committed = std::fs::read(&path).expect("read golden file");
    assert_eq!(bytes, committed, "the encoding changed: bless deliberately");
    let back = CorrectionRequest::decode(committed.as_slice()).expect("decode");
    assert_eq!(back, golden_request());
}
