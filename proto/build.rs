//! Compile `ikq/v1/*.proto` with protox (pure Rust, no system protoc) and generate prost code,
//! and from the same descriptors the episode table's columns (`columns.rs`).

use std::fmt::Write as _;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let files = [
        "ikq/v1/error.proto",
        "ikq/v1/scene.proto",
        "ikq/v1/params.proto",
        "ikq/v1/correction.proto",
        "ikq/v1/jobs.proto",
        "ikq/v1/trace.proto",
    ];
    for f in files {
        println!("cargo:rerun-if-changed={f}");
    }
    let descriptors = protox::compile(files, ["."])?;
    let columns = episode_columns(&descriptors)?;
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("columns.rs"), columns)?;
    // The parameters convert to and from the corrector library's `Params` through serde, so
    // no list of their names is written in Rust besides the library's own.
    prost_build::Config::new()
        .type_attribute(
            "ikq.v1.CorrectorParams",
            "#[derive(serde::Serialize, serde::Deserialize)] #[serde(default, deny_unknown_fields)]",
        )
        .compile_fds(descriptors)?;
    Ok(())
}

// `FieldDescriptorProto`'s label and the scalar types `EpisodeResult` may hold.
const LABEL_REPEATED: i32 = 3;
const TYPE_DOUBLE: i32 = 1;
const TYPE_UINT64: i32 = 4;
const TYPE_BOOL: i32 = 8;
const TYPE_STRING: i32 = 9;
const TYPE_UINT32: i32 = 13;

/// `EPISODE_COLUMNS` and `episode_values`: every scalar field of `ikq.v1.EpisodeResult` in
/// declaration order (lists are left out), so a field added to the message is a column of
/// every episodes table without a line of Rust.
fn episode_columns(
    fds: &prost_types::FileDescriptorSet,
) -> Result<String, Box<dyn std::error::Error>> {
    let message = fds
        .file
        .iter()
        .filter(|f| f.package() == "ikq.v1")
        .flat_map(|f| &f.message_type)
        .find(|m| m.name() == "EpisodeResult")
        .ok_or("no ikq.v1.EpisodeResult")?;
    let mut names = String::new();
    let mut values = String::new();
    for f in message
        .field
        .iter()
        .filter(|f| f.label() as i32 != LABEL_REPEATED)
    {
        let name = f.name();
        let optional = f.proto3_optional();
        let value = match (f.r#type() as i32, optional) {
            (TYPE_DOUBLE, true) => format!("e.{name}.map(|v| v.to_string()).unwrap_or_default()"),
            (TYPE_DOUBLE | TYPE_UINT32 | TYPE_UINT64 | TYPE_BOOL, false) => {
                format!("e.{name}.to_string()")
            }
            (TYPE_STRING, false) => format!("e.{name}.clone()"),
            (t, _) => {
                return Err(format!("EpisodeResult.{name}: no column for field type {t}").into());
            }
        };
        writeln!(names, "    {name:?},")?;
        writeln!(values, "        {value},")?;
    }
    Ok(format!(
        "/// The scalar fields of `EpisodeResult`, in the order the message declares them.\n\
         pub const EPISODE_COLUMNS: &[&str] = &[\n{names}];\n\n\
         /// One episode's value of each of [`EPISODE_COLUMNS`], as text: numbers and booleans as\n\
         /// Rust prints them, an absent optional as \"\", a string as it is (quote it for the\n\
         /// table's format).\n\
         pub fn episode_values(e: &crate::v1::EpisodeResult) -> Vec<String> {{\n    vec![\n{values}    ]\n}}\n"
    ))
}
