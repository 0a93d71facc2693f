use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, FixedSizeListArray, Float32Array, Int64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;

use super::*;
use crate::episode::align::load_training_set;
use crate::episode::store::EpisodeStore;

fn tendon() -> RobotProfile {
    crate::robots::profile("tendon-1dof").unwrap()
}

/// Tick `k` of test episode `e`: 4 state and 3 command values, exact in f32.
fn tick(e: usize, k: usize) -> (Vec<f32>, Vec<f32>) {
    let x = k as f32 * 0.125 + e as f32;
    (
        vec![0.5 * x, 100.0 + x, 120.0 - x, 90.0 + 2.0 * x],
        vec![0.25 * x, -0.25 * x, 0.125],
    )
}

/// A LeRobot dataset of episodes with `lengths` ticks written the way
/// another tool would: no kata columns, the names as `{"motors": [...]}`.
fn write_dataset(root: &Path, lengths: &[usize], names: serde_json::Value) {
    let item = Arc::new(Field::new_list_field(DataType::Float32, true));
    let vector = |rows: &[Vec<f32>], n: i32| -> ArrayRef {
        let values: Float32Array = rows.iter().flatten().copied().collect();
        Arc::new(FixedSizeListArray::try_new(item.clone(), n, Arc::new(values), None).unwrap())
    };
    let (mut s, mut u, mut ep, mut fi, mut idx) = (vec![], vec![], vec![], vec![], vec![]);
    for (e, &n) in lengths.iter().enumerate() {
        for k in 0..n {
            let (a, b) = tick(e, k);
            s.push(a);
            u.push(b);
            ep.push(e as i64);
            fi.push(k as i64);
            idx.push(idx.len() as i64);
        }
    }
    let ts: Vec<f32> = fi.iter().map(|k| *k as f32 / 5.0).collect();
    let schema = Arc::new(Schema::new(vec![
        Field::new(
            "observation.state",
            DataType::FixedSizeList(item.clone(), 4),
            true,
        ),
        Field::new("action", DataType::FixedSizeList(item.clone(), 3), true),
        Field::new("timestamp", DataType::Float32, true),
        Field::new("frame_index", DataType::Int64, true),
        Field::new("episode_index", DataType::Int64, true),
        Field::new("index", DataType::Int64, true),
        Field::new("task_index", DataType::Int64, true),
    ]));
    let zeros = vec![0i64; ep.len()];
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            vector(&s, 4),
            vector(&u, 3),
            Arc::new(Float32Array::from(ts)),
            Arc::new(Int64Array::from(fi)),
            Arc::new(Int64Array::from(ep)),
            Arc::new(Int64Array::from(idx)),
            Arc::new(Int64Array::from(zeros)),
        ],
    )
    .unwrap();
    let path = root.join("data/chunk-000/file-000.parquet");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut w = ArrowWriter::try_new(std::fs::File::create(&path).unwrap(), schema, None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
    let total: usize = lengths.iter().sum();
    let info = serde_json::json!({
        "codebase_version": "v3.0",
        "robot_type": "tendon",
        "total_episodes": lengths.len(),
        "total_frames": total,
        "fps": 5,
        "data_path": DATA_PATH,
        "video_path": null,
        "features": {
            "observation.state": {"dtype": "float32", "shape": [4], "names": names},
            "action": {"dtype": "float32", "shape": [3], "names": ["lref0", "lref1", "lref2"]},
            "timestamp": {"dtype": "float32", "shape": [1], "names": null},
            "frame_index": {"dtype": "int64", "shape": [1], "names": null},
            "episode_index": {"dtype": "int64", "shape": [1], "names": null},
            "index": {"dtype": "int64", "shape": [1], "names": null},
            "task_index": {"dtype": "int64", "shape": [1], "names": null}
        }
    });
    std::fs::create_dir_all(root.join("meta")).unwrap();
    std::fs::write(root.join(INFO_FILE), info.to_string()).unwrap();
}

fn state_names() -> serde_json::Value {
    serde_json::json!({"motors": ["theta", "f0", "f1", "f2"]})
}

/// Every tick of every training episode in `dir`: (id, labels, s, u).
type Ticks = Vec<(
    String,
    BTreeMap<String, String>,
    Vec<Vec<f64>>,
    Vec<Vec<f64>>,
)>;

fn ticks(dir: &Path) -> Ticks {
    load_training_set(dir, &tendon())
        .unwrap()
        .into_iter()
        .map(|l| {
            (
                l.info.id,
                l.episode.labels,
                l.episode.state,
                l.episode.command,
            )
        })
        .collect()
}

#[test]
fn import_gives_back_every_tick_and_export_import_keeps_ids_and_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("other-tool");
    write_dataset(&src, &[7, 5], state_names());
    let first = tmp.path().join("episodes");
    let mut calls = 0;
    let report = import(&ImportOptions::new(&src, &first), &tendon(), &mut |_, _| {
        calls += 1
    })
    .unwrap();
    assert_eq!((report.episodes, report.frames, calls), (2, 12, 2));
    let got = ticks(&first);
    assert_eq!(got.len(), 2);
    for (e, (id, _, s, u)) in got.iter().enumerate() {
        assert_eq!(id, &format!("lerobot-other-tool-{e:06}"));
        assert_eq!(s.len(), [7, 5][e], "episode {e}");
        for k in 0..s.len() {
            let (a, b) = tick(e, k);
            let a: Vec<f64> = a.into_iter().map(f64::from).collect();
            let b: Vec<f64> = b.into_iter().map(f64::from).collect();
            assert_eq!(s[k], a, "state of episode {e} tick {k}");
            assert_eq!(u[k], b, "command of episode {e} tick {k}");
        }
    }
    // A second import into the same directory overwrites nothing.
    let again = import(&ImportOptions::new(&src, &first), &tendon(), &mut |_, _| {}).unwrap();
    assert_eq!((again.episodes, again.skipped_existing), (0, 2));

    // Relabel one, export, import the export elsewhere: same ids, labels, ticks.
    let store = EpisodeStore::new(&first);
    let edit = crate::episode::store::MetaEdit {
        set_labels: BTreeMap::from([("f_style".to_string(), "150".to_string())]),
        ..Default::default()
    };
    store.relabel(&got[1].0, &edit).unwrap();
    let exported = tmp.path().join("exported");
    let opts = ExportOptions {
        episodes: first.clone(),
        out: exported.clone(),
        robot_type: None,
        frames: FrameExport::Images,
        checkpoint: None,
        task: Some("reach".into()),
    };
    let rep = export(&opts, &tendon(), &mut |_, _| {}).unwrap();
    assert_eq!(
        (rep.episodes, rep.frames, rep.data_files, rep.tasks),
        (2, 12, 1, 1)
    );
    let info = read_info(&exported).unwrap();
    assert_eq!(
        (info.fps, info.total_frames, info.total_episodes),
        (5.0, 12, 2)
    );
    assert_eq!(
        info.features[STATE_FEATURE].entry_names().unwrap(),
        vec!["theta", "f0", "f1", "f2"]
    );
    let text = std::fs::read_to_string(exported.join(INFO_FILE)).unwrap();
    assert!(text.contains("\"fps\": 5,"), "{text}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(exported.join(STATS_FILE)).unwrap()).unwrap();
    // theta = 0.5 x, x from 0 (episode 0 tick 0) to 1.5 (episode 1 tick 4).
    assert_eq!(stats[STATE_FEATURE]["min"][0], 0.0);
    assert_eq!(stats[STATE_FEATURE]["max"][0], 0.75);
    assert_eq!(stats["index"]["max"][0], 11.0);
    assert_eq!(stats[STATE_FEATURE]["count"][0], 12);

    let second = tmp.path().join("episodes-2");
    import(
        &ImportOptions::new(&exported, &second),
        &tendon(),
        &mut |_, _| {},
    )
    .unwrap();
    let back = ticks(&second);
    assert_eq!(back.len(), 2);
    for ((id_a, _, s_a, u_a), (id_b, labels_b, s_b, u_b)) in got.iter().zip(&back) {
        assert_eq!(id_a, id_b);
        assert_eq!((s_a, u_a), (s_b, u_b), "{id_a}");
        assert_eq!(labels_b.get("task").map(String::as_str), Some("reach"));
    }
    assert_eq!(back[1].1.get("f_style").map(String::as_str), Some("150"));
    // Exporting into a directory that holds something is refused.
    let again = export(&opts, &tendon(), &mut |_, _| {}).unwrap_err();
    assert!(again.to_string().contains("not empty"), "{again}");
}

#[test]
fn malformed_datasets_name_the_file_and_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("episodes");
    let err = |root: &Path| {
        import(&ImportOptions::new(root, &out), &tendon(), &mut |_, _| {})
            .unwrap_err()
            .to_string()
    };
    // State names that are not the profile's, and a width that does not fit.
    let a = tmp.path().join("a");
    write_dataset(&a, &[3], serde_json::json!(["x", "y", "z", "w"]));
    let info_path = a.join(INFO_FILE);
    let text = std::fs::read_to_string(&info_path).unwrap();
    std::fs::write(&info_path, text.replace("\"shape\":[4]", "\"shape\":[5]")).unwrap();
    let e = err(&a);
    assert!(e.contains("a/meta/info.json"), "{e}");
    assert!(e.contains("features.observation.state.names"), "{e}");
    assert!(e.contains("theta, f0, f1, f2"), "{e}");
    // No fps.
    let b = tmp.path().join("b");
    write_dataset(&b, &[3], state_names());
    let text = std::fs::read_to_string(b.join(INFO_FILE)).unwrap();
    std::fs::write(b.join(INFO_FILE), text.replace("\"fps\":5,", "")).unwrap();
    let e = err(&b);
    assert!(e.contains("b/meta/info.json") && e.contains("`fps`"), "{e}");
    // An older format.
    std::fs::write(b.join(INFO_FILE), text.replace("v3.0", "v2.1")).unwrap();
    let e = err(&b);
    assert!(e.contains("codebase_version") && e.contains("v2.1"), "{e}");
    // A data file without the action column.
    let c = tmp.path().join("c");
    write_dataset(&c, &[3], state_names());
    let text = std::fs::read_to_string(c.join(INFO_FILE)).unwrap();
    std::fs::write(
        c.join(INFO_FILE),
        text.replace("\"action\"", "\"action.joints\""),
    )
    .unwrap();
    let mut opts = ImportOptions::new(&c, &out);
    opts.action_feature = "action.joints".into();
    let e = import(&opts, &tendon(), &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("data/chunk-000/file-000.parquet"), "{e}");
    assert!(e.contains("field `action.joints`"), "{e}");
    // Nothing was written by the failed imports.
    assert!(EpisodeStore::new(&out)
        .list()
        .map_or(true, |l| l.is_empty()));
}

/// A camera robot: PR2's state is its image latent, so a dataset of
/// commands and embedded images is all an import needs; the frames come
/// back pixel for pixel, and export embeds them again.
#[test]
fn camera_frames_import_and_export_as_embedded_images() {
    use arrow_array::{BinaryArray, StringArray, StructArray};
    let pr2 = crate::robots::profile("pr2").unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("pr2-set");
    let n = 6usize;
    let frame = |k: usize| {
        let rgb: Vec<u8> = (0..96 * 96)
            .flat_map(|i| [(k * 40) as u8, (i % 96) as u8, (i / 96) as u8])
            .collect();
        crate::wire::image::Frame::new(96, 96, rgb).unwrap()
    };
    let png: Vec<Vec<u8>> = (0..n)
        .map(|k| crate::wire::image::encode_png(&frame(k)).unwrap())
        .collect();
    let item = Arc::new(Field::new_list_field(DataType::Float32, true));
    let action: Float32Array = (0..n * 7).map(|i| (i as f32) * 0.01 - 0.2).collect();
    let image_fields = arrow_schema::Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ]);
    let images = StructArray::try_new(
        image_fields.clone(),
        vec![
            Arc::new(BinaryArray::from_iter_values(png.iter())),
            Arc::new(StringArray::from(vec![None::<&str>; n])),
        ],
        None,
    )
    .unwrap();
    let schema = Arc::new(Schema::new(vec![
        Field::new("action", DataType::FixedSizeList(item.clone(), 7), true),
        Field::new(
            "observation.images.head",
            DataType::Struct(image_fields),
            true,
        ),
        Field::new("frame_index", DataType::Int64, true),
        Field::new("episode_index", DataType::Int64, true),
    ]));
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(FixedSizeListArray::try_new(item, 7, Arc::new(action), None).unwrap()),
            Arc::new(images),
            Arc::new(Int64Array::from_iter_values(0..n as i64)),
            Arc::new(Int64Array::from(vec![0i64; n])),
        ],
    )
    .unwrap();
    let path = src.join("data/chunk-000/file-000.parquet");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut w = ArrowWriter::try_new(std::fs::File::create(&path).unwrap(), schema, None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
    let rate = pr2.control_rate_hz;
    let info = serde_json::json!({
        "codebase_version": "v3.0", "fps": rate, "total_episodes": 1,
        "features": {
            "action": {"dtype": "float32", "shape": [7], "names": null},
            "observation.images.head": {"dtype": "image", "shape": [96, 96, 3],
                                        "names": ["height", "width", "channel"]},
            "frame_index": {"dtype": "int64", "shape": [1], "names": null},
            "episode_index": {"dtype": "int64", "shape": [1], "names": null}
        }
    });
    std::fs::create_dir_all(src.join("meta")).unwrap();
    std::fs::write(src.join(INFO_FILE), info.to_string()).unwrap();

    let episodes = tmp.path().join("episodes");
    let report = import(&ImportOptions::new(&src, &episodes), &pr2, &mut |_, _| {}).unwrap();
    assert_eq!((report.episodes, report.frames), (1, n));
    let loaded = load_training_set(&episodes, &pr2).unwrap();
    assert_eq!(loaded.len(), 1);
    let l = &loaded[0];
    assert_eq!(l.episode.len(), n);
    assert_eq!(l.frames.len(), n);
    for k in 0..n {
        assert_eq!(l.frames[k], frame(k), "frame {k}");
        let want: Vec<f64> = (0..7)
            .map(|j| ((k * 7 + j) as f32 * 0.01 - 0.2) as f64)
            .collect();
        assert_eq!(l.episode.command[k], want, "command {k}");
    }

    let out = tmp.path().join("exported");
    let opts = ExportOptions {
        episodes: episodes.clone(),
        out: out.clone(),
        robot_type: None,
        frames: FrameExport::Images,
        checkpoint: None,
        task: None,
    };
    export(&opts, &pr2, &mut |_, _| {}).unwrap();
    let info = read_info(&out).unwrap();
    let camera = camera_feature(&pr2).unwrap();
    assert_eq!(info.features[&camera].dtype, "image");
    assert_eq!(info.features[&camera].shape, vec![96, 96, 3]);
    // The state is the image latent: no `observation.state` of it.
    assert!(!info.features.contains_key(STATE_FEATURE));
    let again = tmp.path().join("episodes-2");
    import(&ImportOptions::new(&out, &again), &pr2, &mut |_, _| {}).unwrap();
    let back = load_training_set(&again, &pr2).unwrap();
    assert_eq!(back[0].frames, l.frames);
    assert_eq!(back[0].episode.command, l.episode.command);
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join(STATS_FILE)).unwrap()).unwrap();
    // Green is the column (0..95) of every frame: mean 47.5 / 255.
    let green = stats[&camera]["mean"][1][0][0].as_f64().unwrap();
    assert!((green - 47.5 / 255.0).abs() < 1e-9, "{green}");

    // As video: the feature says so, the frames leave the data files, and
    // the episode's row says where in which MP4 its frames are.
    let out = tmp.path().join("as-video");
    let opts = ExportOptions {
        episodes: episodes.clone(),
        out: out.clone(),
        robot_type: None,
        frames: FrameExport::Video,
        checkpoint: None,
        task: None,
    };
    let rep = export(&opts, &pr2, &mut |_, _| {}).unwrap();
    assert_eq!((rep.data_files, rep.video_files), (1, 1));
    let info = read_info(&out).unwrap();
    let feature = &info.features[&camera];
    assert_eq!(feature.dtype, "video");
    let details = feature.info.as_ref().unwrap();
    assert_eq!(details["video.codec"], "h264");
    assert_eq!(details["video.fps"], rate as u64);
    assert_eq!(info.video_path.as_deref(), Some(VIDEO_PATH));
    let mp4 = out.join(format!("videos/{camera}/chunk-000/file-000.mp4"));
    assert!(std::fs::metadata(&mp4).unwrap().len() > (n * 96 * 96) as u64);
    let data = std::fs::File::open(out.join("data/chunk-000/file-000.parquet")).unwrap();
    let reader =
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(data).unwrap();
    assert!(reader.schema().field_with_name(&camera).is_err());
    let meta = std::fs::File::open(out.join(EPISODES_FILE)).unwrap();
    let batch = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(meta)
        .unwrap()
        .build()
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    let to = batch
        .column_by_name(&format!("videos/{camera}/to_timestamp"))
        .unwrap()
        .as_any()
        .downcast_ref::<arrow_array::Float64Array>()
        .unwrap()
        .value(0);
    assert!((to - n as f64 / rate).abs() < 1e-9, "{to}");
}
