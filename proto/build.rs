//! Compile `ikq/v1/*.proto` with protox (pure Rust, no system protoc) and generate prost code,
//! and from the same descriptors the episode table's columns and a cell's summed counters
//! (`columns.rs`).

use std::fmt::Write as _;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let files = [
        "ikq/v1/error.proto",
        "ikq/v1/scene.proto",
        "ikq/v1/params.proto",
        "ikq/v1/correction.proto",
        "ikq/v1/jobs.proto",
        "ikq/v1/trace.proto",
        "ikq/v1/report.proto",
    ];
    for f in files {
        println!("cargo:rerun-if-changed={f}");
    }
    let descriptors = protox::compile(files, ["."])?;
    let columns = episode_columns(&descriptors)? + &cell_counters(&descriptors)?;
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("columns.rs"), columns)?;
    // The parameters convert to and from the corrector library's `Params` through serde, so
    // no list of their names is written in Rust besides the library's own.
    let mut config = prost_build::Config::new();
    config.type_attribute(
        "ikq.v1.CorrectorParams",
        "#[derive(serde::Serialize, serde::Deserialize)] #[serde(default, deny_unknown_fields)]",
    );
    // `summary.json` is these messages as serde writes them (report.proto says how), its maps
    // in key order.
    for m in SUMMARY_MESSAGES {
        config.type_attribute(format!("ikq.v1.{m}"), "#[derive(serde::Serialize)]");
    }
    config.btree_map([
        ".ikq.v1.RunSummary",
        ".ikq.v1.Provenance",
        ".ikq.v1.Software",
    ]);
    config.field_attribute(
        "ikq.v1.CellSummary.mode",
        "#[serde(serialize_with = \"crate::serialize_mode_name\")]",
    );
    config.compile_fds(descriptors)?;
    Ok(())
}

/// The messages of `report.proto`, written as JSON.
const SUMMARY_MESSAGES: [&str; 8] = [
    "RunSummary",
    "RunStats",
    "FailedJob",
    "Provenance",
    "Build",
    "Machine",
    "Software",
    "CellSummary",
];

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
    let message = find(fds, "EpisodeResult")?;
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

fn find<'a>(
    fds: &'a prost_types::FileDescriptorSet,
    name: &str,
) -> Result<&'a prost_types::DescriptorProto, Box<dyn std::error::Error>> {
    fds.file
        .iter()
        .filter(|f| f.package() == "ikq.v1")
        .flat_map(|f| &f.message_type)
        .find(|m| m.name() == name)
        .ok_or_else(|| format!("no ikq.v1.{name}").into())
}

/// `add_episode_counters`: every `uint64` field of `CellSummary` named as a `uint32` field of
/// `EpisodeResult` is that field summed over the cell's episodes, so a counter added to both
/// messages is in every cell's summary without a line of Rust.
fn cell_counters(
    fds: &prost_types::FileDescriptorSet,
) -> Result<String, Box<dyn std::error::Error>> {
    let episode = find(fds, "EpisodeResult")?;
    let cell = find(fds, "CellSummary")?;
    let mut adds = String::new();
    for f in cell
        .field
        .iter()
        .filter(|f| f.r#type() as i32 == TYPE_UINT64)
    {
        let name = f.name();
        let counted = episode.field.iter().any(|e| {
            e.name() == name
                && e.r#type() as i32 == TYPE_UINT32
                && e.label() as i32 != LABEL_REPEATED
        });
        if counted {
            writeln!(adds, "    cell.{name} += u64::from(e.{name});")?;
        }
    }
    Ok(format!(
        "\n/// Add one episode's counters to the cell's: each `CellSummary` count named as an\n\
         /// `EpisodeResult` field (generated from the two messages).\n\
         pub fn add_episode_counters(cell: &mut crate::v1::CellSummary, e: &crate::v1::EpisodeResult) {{\n{adds}}}\n"
    ))
}
