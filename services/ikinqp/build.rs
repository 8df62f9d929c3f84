//! The shipped models are the directories under `models/` (each as `ikq-export-model` writes
//! it: `<name>/<name>_peg.{urdf,srdf,scene.json,cell.json}`): this writes `shipped.rs`, their files
//! embedded, the default (`kinova3`) first, so exporting an arm into `models/` ships it.

use std::fmt::Write as _;
use std::path::Path;

const DEFAULT: &str = "kinova3";

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    println!("cargo:rerun-if-changed={}", root.display());
    let mut names: Vec<String> = std::fs::read_dir(&root)
        .expect("services/ikinqp/models")
        .filter_map(|e| e.ok())
        .filter(|e| {
            e.path()
                .join(format!("{}_peg.urdf", e.file_name().to_string_lossy()))
                .is_file()
        })
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort_by_key(|n| (n != DEFAULT, n.clone()));
    assert_eq!(
        names.first().map(String::as_str),
        Some(DEFAULT),
        "models/{DEFAULT} missing"
    );
    let mut out = String::from("&[\n");
    for name in &names {
        let file = |suffix: &str| {
            let path = root.join(name).join(format!("{name}_peg.{suffix}"));
            println!("cargo:rerun-if-changed={}", path.display());
            format!("include_str!({:?})", path.display().to_string())
        };
        let _ = writeln!(
            out,
            "    Shipped {{ name: {name:?}, urdf: {}, srdf: {}, scene: {}, cell: {} }},",
            file("urdf"),
            file("srdf"),
            file("scene.json"),
            file("cell.json")
        );
    }
    out.push_str("]\n");
    let dest = Path::new(&std::env::var("OUT_DIR").expect("OUT_DIR")).join("shipped.rs");
    std::fs::write(dest, out).expect("write shipped.rs");
}
