//! Compile `ikq/v1/*.proto` with protox (pure Rust, no system protoc) and generate prost code.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let files = [
        "ikq/v1/error.proto",
        "ikq/v1/scene.proto",
        "ikq/v1/correction.proto",
        "ikq/v1/jobs.proto",
        "ikq/v1/trace.proto",
    ];
    for f in files {
        println!("cargo:rerun-if-changed={f}");
    }
    let descriptors = protox::compile(files, ["."])?;
    prost_build::Config::new().compile_fds(descriptors)?;
    Ok(())
}
