// The shared library's SONAME, so that programs linked against it record libavservo_c.so, not a path.
fn main() {
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libavservo_c.so");
    }
}
