use super::*;

fn profile() -> RobotProfile {
    crate::robots::profile("tendon-1dof").unwrap()
}

fn episode() -> Episode {
    Episode {
        id: "demo_x".into(),
        labels: BTreeMap::from([("r".into(), "0.04".into()), ("beta".into(), "0.1".into())]),
        state: vec![vec![0.1, 1.0 / 3.0, 2.0, 3.0], vec![-1e-17, 5.5, 6.25, 7.0]],
        command: vec![vec![0.3, 0.31, 0.32], vec![0.299_999_999_999_1, 0.2, 0.4]],
    }
}

#[test]
fn header_matches_the_golden_file() {
    assert_eq!(
        header(&profile()),
        "t,theta_rad,f0_n,f1_n,f2_n,lref0_m,lref1_m,lref2_m"
    );
}

#[test]
fn round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b_ep.csv");
    let ep = episode();
    write_csv(&path, &ep, &profile(), 0.2).unwrap();
    let back = read_csv(&path, &profile()).unwrap();
    assert_eq!(back.id, "b_ep");
    assert_eq!(back.labels, ep.labels);
    assert_eq!(back.state, ep.state);
    assert_eq!(back.command, ep.command);
    write_csv(&dir.path().join("a_ep.csv"), &ep, &profile(), 0.2).unwrap();
    std::fs::write(dir.path().join("notes.txt"), "x").unwrap();
    let all = read_dir(dir.path(), &profile()).unwrap();
    let ids: Vec<_> = all.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["a_ep", "b_ep"]);
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn errors_name_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.csv");
    let h = header(&profile());
    std::fs::write(&path, format!("{h}\n0,1,2,3,4,5,6,7\n1,1,2,x,4,5,6,7\n")).unwrap();
    let err = read_csv(&path, &profile()).unwrap_err().to_string();
    assert!(
        err.contains("bad.csv") && err.contains("line 3") && err.contains("column 4"),
        "{err}"
    );
    assert!(err.contains("f1_n"), "{err}");
    std::fs::write(&path, "t,theta_rad\n0,1\n").unwrap();
    let err = read_csv(&path, &profile()).unwrap_err().to_string();
    assert!(err.contains("bad.csv") && err.contains("line 1"), "{err}");
    std::fs::write(&path, format!("{h}\n0,1,2,3,4,5,6\n")).unwrap();
    let err = read_csv(&path, &profile()).unwrap_err().to_string();
    assert!(
        err.contains("line 2") && err.contains("expected 8 fields"),
        "{err}"
    );
    std::fs::write(&path, format!("{h}\n1,1,2,3,4,5,6,7\n")).unwrap();
    let err = read_csv(&path, &profile()).unwrap_err().to_string();
    assert!(err.contains("tick index 0"), "{err}");
    let mut ep = episode();
    ep.state[1].pop();
    let err = write_csv(&path, &ep, &profile(), 0.2)
        .unwrap_err()
        .to_string();
    assert!(err.contains("tick 1"), "{err}");
}
