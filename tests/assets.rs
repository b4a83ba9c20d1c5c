//! The binary finds its assets wherever it runs: from another working directory, from an
//! `assets/` beside a copied executable, from `$PUSHGRASP_ASSETS`, and — with nothing on disk —
//! from the copies embedded in it.

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_pushgrasp");

fn urdf_used(bin: &Path, cwd: &Path, env: &[(&str, &Path)]) -> String {
    let mut c = Command::new(bin);
    c.args(["robot", "--no-reach", "--json"]).current_dir(cwd);
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8(o.stdout).unwrap().lines().last().unwrap()).unwrap();
    v["urdf"].as_str().unwrap().to_string()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let t = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &t);
        } else {
            std::fs::copy(&p, &t).unwrap();
        }
    }
}

#[test]
fn assets_are_found_wherever_the_binary_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    // Another working directory: the source checkout's assets.
    let u = urdf_used(Path::new(BIN), tmp.path(), &[]);
    assert!(Path::new(&u).starts_with(&src), "{u}");
    // A copied binary with assets beside it uses those.
    let bin_dir = tmp.path().join("bin");
    std::fs::create_dir_all(&bin_dir).unwrap();
    let copy = bin_dir.join("pushgrasp");
    std::fs::copy(BIN, &copy).unwrap();
    copy_dir(&src.join("robots"), &bin_dir.join("assets/robots"));
    let u = urdf_used(&copy, Path::new("/"), &[]);
    assert!(Path::new(&u).starts_with(bin_dir.join("assets")), "{u}");
    // The environment variable wins.
    let elsewhere = tmp.path().join("elsewhere");
    copy_dir(&src.join("robots"), &elsewhere.join("robots"));
    let u = urdf_used(&copy, Path::new("/"), &[("PUSHGRASP_ASSETS", &elsewhere)]);
    assert!(Path::new(&u).starts_with(&elsewhere), "{u}");
    // One that points nowhere is an error naming it.
    let o = Command::new(&copy)
        .args(["robot", "--no-reach"])
        .env("PUSHGRASP_ASSETS", tmp.path().join("nothing"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("PUSHGRASP_ASSETS"));
    // The embedded copies, written to the cache, are the files themselves.
    let cache = tmp.path().join("cache");
    std::env::set_var("XDG_CACHE_HOME", &cache);
    let d = pushgrasp::assets::extract_embedded().unwrap();
    assert!(d.starts_with(&cache));
    for (rel, bytes) in pushgrasp::assets::EMBEDDED {
        assert_eq!(std::fs::read(d.join(rel)).unwrap(), *bytes, "{rel}");
    }
    let cases = d.join("cases/adversarial");
    assert!(std::fs::read_dir(cases).unwrap().count() >= 8);
}
