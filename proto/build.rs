//! Compile `ikq/v1/*.proto` with protox (pure Rust, no system protoc) and generate prost code.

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
