//! `diffmorl metrics`.

use super::*;

#[test]
fn metrics_on_csv_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("front.csv");
    std::fs::write(&csv, "run,energy\n1,3\n2,2\n3,1\n1,1\n").unwrap();
    let v = json(&ok(&["metrics", csv.to_str().unwrap(), "--json"]));
    assert_eq!(v["hv"], 6.0);
    assert_eq!(v["n_points"], 4);
    assert_eq!(v["n_nondominated"], 3);
    // SP on (1,3),(2,2),(3,1): per objective gaps 1,1 → (1+1+1+1)/2 = 2.
    assert_eq!(v["sp"], 2.0);
    let js = dir.path().join("front.json");
    std::fs::write(&js, "[[1,3],[2,2],[3,1]]").unwrap();
    let v = json(&ok(&[
        "metrics",
        js.to_str().unwrap(),
        "--json",
        "--ref",
        "1,1",
    ]));
    // Above (1,1) only the box [1,2]×[1,2] has area.
    assert_eq!(v["hv"], 1.0);
    assert_eq!(v["hv_reference"], serde_json::json!([1.0, 1.0]));
    // EUM over the default grid (501 weights); no IGD without a reference front.
    assert_eq!(v["eum_weights"], 501);
    assert_eq!(v["cardinality"], 3);
    assert!(v["igd"].is_null() && v["igd_reference"].is_null(), "{v}");
    // 3 weights (0,1), (½,½), (1,0): best utilities 3, 2, 3. IGD against (0,4), (4,0):
    // both are √2 from (1,3) and (3,1).
    let front = dir.path().join("ref.json");
    std::fs::write(&front, "[[0,4],[4,0]]").unwrap();
    let v = json(&ok(&[
        "metrics",
        csv.to_str().unwrap(),
        "--json",
        "--weights",
        "3",
        "--igd-front",
        front.to_str().unwrap(),
    ]));
    assert_eq!(v["hv_reference"], serde_json::json!([0.0, 0.0]));
    assert_eq!(v["eum_weights"], 3);
    assert!(
        (v["eum"].as_f64().unwrap() - 8.0 / 3.0).abs() < 1e-12,
        "{v}"
    );
    assert!(
        (v["igd"].as_f64().unwrap() - 2f64.sqrt()).abs() < 1e-12,
        "{v}"
    );
    assert_eq!(v["igd_reference"], front.to_str().unwrap());
    fails(
        &["metrics", csv.to_str().unwrap(), "--weights", "1"],
        &["--weights"],
    );
    std::fs::write(&front, "[[0,4,1]]").unwrap();
    fails(
        &[
            "metrics",
            csv.to_str().unwrap(),
            "--igd-front",
            front.to_str().unwrap(),
        ],
        &["--igd-front", "3 values"],
    );
    let text = ok(&["metrics", js.to_str().unwrap()]);
    assert!(
        text.contains("hypervolume")
            && text.contains("non-dominated:  3")
            && text.contains("(reference point [0, 0])")
            && text.contains("EUM:")
            && text.contains("IGD:            n/a"),
    );
}

#[test]
fn metrics_errors_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "1,2\n3\n").unwrap();
    fails(&["metrics", bad.to_str().unwrap()], &["bad.csv", "point 1"]);
    fails(&["metrics", "/nonexistent/x.csv"], &["/nonexistent/x.csv"]);
    let good = dir.path().join("good.csv");
    std::fs::write(&good, "1,2\n").unwrap();
    fails(
        &["metrics", good.to_str().unwrap(), "--ref", "0,0,0"],
        &["--ref", "3 values"],
    );
}
