//! Builds the C++ shims in `cpp/`, one static library per native library so that touching
//! one bridge recompiles only its shim, and links Debian's Bullet (float64), PCL and OpenCV.

use std::env;

/// Reads an environment variable and tells cargo to rerun when it changes (as tch's build does).
fn env_var(name: &str) -> Option<String> {
    println!("cargo:rerun-if-env-changed={name}");
    env::var(name).ok()
}

fn probe(name: &str) -> pkg_config::Library {
    probe_linking(name, true)
}

/// `link`: whether the library is linked (else its compile flags alone are read).
fn probe_linking(name: &str, link: bool) -> pkg_config::Library {
    pkg_config::Config::new()
        .cargo_metadata(link)
        .probe(name)
        .unwrap_or_else(|e| {
            panic!("pkg-config could not find {name} ({e}); run scripts/setup-deps")
        })
}

fn shim(
    bridge: &str,
    source: &str,
    lib: &str,
    includes: &[std::path::PathBuf],
    defines: &[(String, Option<String>)],
) {
    let mut build = cxx_build::bridge(bridge);
    build
        .file(source)
        .std("c++17")
        .flag_if_supported("-w")
        .opt_level(2);
    for inc in includes {
        build.include(inc);
    }
    for (k, v) in defines {
        build.define(k, v.as_deref());
    }
    build.compile(lib);
    println!("cargo:rerun-if-changed={bridge}");
    println!("cargo:rerun-if-changed={source}");
    println!("cargo:rerun-if-changed={}", source.replace(".cc", ".h"));
}

fn main() {
    let _ = env_var("LIBTORCH");

    // The shared structs are compiled once, with no native dependency.
    cxx_build::bridge("src/ffi/common.rs")
        .std("c++17")
        .compile("pushgrasp_common");
    println!("cargo:rerun-if-changed=src/ffi/common.rs");

    // Bullet, double precision: flags and libraries both from bullet-float64 (never mix).
    let bullet = probe("bullet-float64");
    let bullet_defines: Vec<(String, Option<String>)> =
        bullet.defines.clone().into_iter().collect();
    shim(
        "src/ffi/bullet.rs",
        "cpp/bullet_shim.cc",
        "pushgrasp_bullet",
        &bullet.include_paths,
        &bullet_defines,
    );
    // Extras have no .pc file: link by name.
    println!("cargo:rustc-link-lib=HACD-float64");

    // PCL 1.13 (pkg-config names carry no version suffix). The shim compiles the few
    // templates it uses itself (PCL_NO_PRECOMPILE) instead of linking pcl_features and
    // pcl_filters, whose hundred thousand relocations cost every process start 40 ms.
    let mut pcl_includes = Vec::new();
    for (name, link) in [
        ("pcl_features", false),
        ("pcl_filters", false),
        ("pcl_search", true),
        ("pcl_kdtree", true),
        ("pcl_common", true),
    ] {
        let lib = probe_linking(name, link);
        pcl_includes.extend(lib.include_paths);
    }
    pcl_includes.sort();
    pcl_includes.dedup();
    shim(
        "src/ffi/pcl.rs",
        "cpp/pcl_shim.cc",
        "pushgrasp_pcl",
        &pcl_includes,
        &[("PCL_NO_PRECOMPILE".into(), None)],
    );

    // OpenCV 4.6: only core and imgproc are used.
    let cv_inc = env_var("OPENCV_INCLUDE").unwrap_or_else(|| "/usr/include/opencv4".into());
    shim(
        "src/ffi/opencv.rs",
        "cpp/opencv_shim.cc",
        "pushgrasp_opencv",
        &[cv_inc.into()],
        &[],
    );
    println!("cargo:rustc-link-lib=opencv_imgproc");
    println!("cargo:rustc-link-lib=opencv_core");
}
