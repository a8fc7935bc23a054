//! `wormtouch convert` given something it does not convert.

use super::{stderr, wormtouch};

#[test]
fn convert_of_an_mcap_session_says_so_and_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("again.mcap");
    let o = wormtouch(&[
        "convert",
        "recordings/demo.mcap",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("recordings/demo.mcap: this is already an MCAP session"),
        "{e}"
    );
    assert!(!e.contains("signature"), "{e}");
    assert!(!out.exists(), "nothing written");
}
