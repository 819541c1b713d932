//! Reading a LeRobot v3.0 dataset written by vlamotor back into episodes, one data file at
//! a time. The input is untrusted: every count is checked against the metadata, every
//! index against its neighbours, and what does not fit is an [`ExportError::Malformed`].

use std::fs::File;
use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Int64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::{DataType, Schema};
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};
use serde_json::Value;

use super::write::{image_fields, vector_type};
use super::{
    CODEBASE_VERSION, DATA_PATH, INDEX_COLUMNS, Layout, SPEC_FILE, chunk_file, chunk_path,
    malformed, png_size,
};
use crate::export::dataset::{DatasetEpisode, DatasetSpec, DatasetStep, ExportError, Provenance};
use crate::fsio::{self, FileError};

/// `meta/vlamotor.json` and `meta/info.json` are small; anything larger is not ours.
const MAX_JSON_BYTES: u64 = 16 << 20;

/// Frames of one episode: its steps are held in memory until handed over.
const MAX_EPISODE_FRAMES: u64 = 1_000_000;

/// Rows decoded at a time: bounds the images in memory beyond the episode being built.
const BATCH_ROWS: usize = 64;

/// What `meta/info.json` says that reading relies on.
struct Info {
    total_episodes: u64,
    total_frames: u64,
    total_tasks: u64,
    chunks_size: usize,
}

/// One row of the episode metadata.
struct EpisodeMeta {
    index: u64,
    length: u64,
    data_file: usize,
    from: u64,
    task: Option<String>,
    provenance: Provenance,
}

/// The spec of the dataset in `dir`, checked against its `meta/info.json`, without reading
/// any parquet file: what a merge compares before it reads.
pub fn read_spec(dir: &Path) -> Result<DatasetSpec, ExportError> {
    open(dir).map(|(spec, _, _)| spec)
}

/// Read the dataset in `dir`, handing each episode to `visit` in order (the first error
/// `visit` returns stops the reading and is returned), and return its spec. Only datasets
/// written by vlamotor can be read: they carry `meta/vlamotor.json`.
pub fn read(
    dir: &Path,
    visit: &mut dyn FnMut(DatasetEpisode) -> Result<(), ExportError>,
) -> Result<DatasetSpec, ExportError> {
    let (spec, layout, info) = open(dir)?;
    let tasks = read_tasks(&dir.join("meta/tasks.parquet"), info.total_tasks)?;
    let episodes = read_episodes(dir, &info)?;
    let mut start = 0;
    while start < episodes.len() {
        let file = episodes[start].data_file;
        let end = episodes[start..]
            .iter()
            .position(|e| e.data_file != file)
            .map_or(episodes.len(), |n| start + n);
        let (chunk, f) = chunk_file(file, info.chunks_size);
        let path = chunk_path(dir, "data", chunk, f);
        read_data_file(&path, &spec, &layout, &tasks, &episodes[start..end], visit)?;
        start = end;
    }
    Ok(spec)
}

fn open(dir: &Path) -> Result<(DatasetSpec, Layout, Info), ExportError> {
    let spec_path = dir.join(SPEC_FILE);
    if !spec_path.is_file() {
        return Err(malformed(
            dir,
            format!("it has no `{SPEC_FILE}`: only datasets written by vlamotor can be read back"),
        ));
    }
    let text = fsio::read_text(&spec_path, MAX_JSON_BYTES)?;
    let spec: DatasetSpec =
        serde_json::from_str(&text).map_err(|e| malformed(&spec_path, e.to_string()))?;
    let layout = Layout::new(&spec).map_err(|e| malformed(&spec_path, e))?;
    let info_path = dir.join("meta/info.json");
    let text = fsio::read_text(&info_path, MAX_JSON_BYTES)?;
    let info: Value =
        serde_json::from_str(&text).map_err(|e| malformed(&info_path, e.to_string()))?;
    let info = check_info(&info, &spec, &layout).map_err(|e| malformed(&info_path, e))?;
    Ok((spec, layout, info))
}

fn check_info(info: &Value, spec: &DatasetSpec, layout: &Layout) -> Result<Info, String> {
    let version = info["codebase_version"].as_str().unwrap_or("none");
    if version != CODEBASE_VERSION {
        return Err(format!(
            "its codebase_version is {version}, not {CODEBASE_VERSION}"
        ));
    }
    let count = |key: &str| {
        info[key]
            .as_u64()
            .ok_or_else(|| format!("`{key}` is not a count"))
    };
    let fps = info["fps"].as_f64().ok_or("`fps` is not a number")?;
    if (fps - spec.fps).abs() > 1e-9 {
        return Err(format!("it says {fps} fps, {SPEC_FILE} {}", spec.fps));
    }
    if info["data_path"].as_str() != Some(DATA_PATH) {
        return Err(format!("its data_path is not `{DATA_PATH}`"));
    }
    let expected = layout.info_features();
    for (key, feature) in &expected {
        let found = &info["features"][key];
        if found["dtype"] != feature["dtype"] || found["shape"] != feature["shape"] {
            return Err(format!(
                "feature `{key}` is {} {}, {SPEC_FILE} says {} {}",
                found["dtype"], found["shape"], feature["dtype"], feature["shape"]
            ));
        }
    }
    let chunks_size = count("chunks_size")?;
    if chunks_size == 0 || chunks_size > 1 << 32 {
        return Err(format!("chunks_size {chunks_size} is out of range"));
    }
    let (total_episodes, total_tasks) = (count("total_episodes")?, count("total_tasks")?);
    // Each episode has one task; more tasks than that is not a vlamotor dataset (and would
    // size the task table by an untrusted number).
    if total_tasks > total_episodes {
        return Err(format!(
            "it counts {total_tasks} tasks for {total_episodes} episodes"
        ));
    }
    Ok(Info {
        total_episodes,
        total_frames: count("total_frames")?,
        total_tasks,
        chunks_size: chunks_size as usize,
    })
}

fn reader(
    path: &Path,
    columns: &[&str],
    batch_rows: usize,
) -> Result<(ParquetRecordBatchReader, Schema), ExportError> {
    let file = File::open(path).map_err(|source| FileError::Io {
        action: "open",
        path: path.to_path_buf(),
        source,
    })?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| malformed(path, format!("it is not a readable parquet file: {e}")))?;
    let schema = builder.schema().clone();
    let mut roots = Vec::new();
    for name in columns {
        match schema.index_of(name) {
            Ok(i) => roots.push(i),
            Err(_) => return Err(malformed(path, format!("it has no column `{name}`"))),
        }
    }
    let mask = ProjectionMask::roots(builder.parquet_schema(), roots);
    let reader = builder
        .with_projection(mask)
        .with_batch_size(batch_rows)
        .build()
        .map_err(|e| malformed(path, e.to_string()))?;
    Ok((reader, schema.as_ref().clone()))
}

/// Check that column `name` of `schema` has type `expected`.
fn expect_type(
    path: &Path,
    schema: &Schema,
    name: &str,
    expected: &DataType,
) -> Result<(), ExportError> {
    let found = schema
        .field_with_name(name)
        .map_err(|_| malformed(path, format!("it has no column `{name}`")))?
        .data_type();
    // Only the types matter, not the names or nullability of nested fields.
    if !found.equals_datatype(expected) {
        return Err(malformed(
            path,
            format!("column `{name}` is {found}, not {expected}"),
        ));
    }
    Ok(())
}

fn next_batch(
    path: &Path,
    reader: &mut ParquetRecordBatchReader,
) -> Result<Option<RecordBatch>, ExportError> {
    reader
        .next()
        .transpose()
        .map_err(|e| malformed(path, format!("it does not decode: {e}")))
}

fn column<'a>(
    path: &Path,
    batch: &'a RecordBatch,
    name: &str,
) -> Result<&'a ArrayRef, ExportError> {
    batch
        .column_by_name(name)
        .ok_or_else(|| malformed(path, format!("it has no column `{name}`")))
}

/// A column of integers without gaps.
fn ints(path: &Path, batch: &RecordBatch, name: &str) -> Result<Vec<i64>, ExportError> {
    let array = column(path, batch, name)?;
    let ints = array
        .as_primitive_opt::<Int64Type>()
        .ok_or_else(|| malformed(path, format!("column `{name}` is not int64")))?;
    if ints.null_count() > 0 {
        return Err(malformed(
            path,
            format!("column `{name}` has missing values"),
        ));
    }
    Ok(ints.values().to_vec())
}

/// A column of optional strings (`required`: none missing).
fn texts(
    path: &Path,
    batch: &RecordBatch,
    name: &str,
    required: bool,
) -> Result<Vec<Option<String>>, ExportError> {
    let Some(array) = batch.column_by_name(name) else {
        if required {
            return Err(malformed(path, format!("it has no column `{name}`")));
        }
        return Ok(vec![None; batch.num_rows()]);
    };
    let strings = array
        .as_string_opt::<i32>()
        .ok_or_else(|| malformed(path, format!("column `{name}` is not text")))?;
    if required && strings.null_count() > 0 {
        return Err(malformed(
            path,
            format!("column `{name}` has missing values"),
        ));
    }
    Ok(strings.iter().map(|s| s.map(str::to_string)).collect())
}

/// `meta/tasks.parquet`: the task texts by task_index.
fn read_tasks(path: &Path, total: u64) -> Result<Vec<String>, ExportError> {
    let (mut reader, schema) = reader(path, &["task_index", "task"], 4096)?;
    expect_type(path, &schema, "task_index", &DataType::Int64)?;
    expect_type(path, &schema, "task", &DataType::Utf8)?;
    let mut tasks: Vec<Option<String>> = Vec::new();
    while let Some(batch) = next_batch(path, &mut reader)? {
        let indices = ints(path, &batch, "task_index")?;
        let texts = texts(path, &batch, "task", true)?;
        for (i, text) in indices.into_iter().zip(texts) {
            if i < 0 || i as u64 >= total {
                return Err(malformed(
                    path,
                    format!("task_index {i} is not below total_tasks {total}"),
                ));
            }
            let slot = i as usize;
            if tasks.len() <= slot {
                tasks.resize(slot + 1, None);
            }
            if tasks[slot].replace(text.unwrap_or_default()).is_some() {
                return Err(malformed(path, format!("task_index {i} is listed twice")));
            }
        }
    }
    if tasks.len() as u64 != total || tasks.iter().any(Option::is_none) {
        return Err(malformed(
            path,
            format!("it does not list all {total} tasks of info.json"),
        ));
    }
    Ok(tasks.into_iter().flatten().collect())
}

/// Every episode metadata row, checked for continuity.
fn read_episodes(dir: &Path, info: &Info) -> Result<Vec<EpisodeMeta>, ExportError> {
    const COLUMNS: [&str; 9] = [
        "episode_index",
        "tasks",
        "length",
        "data/chunk_index",
        "data/file_index",
        "dataset_from_index",
        "dataset_to_index",
        "meta/episodes/chunk_index",
        "meta/episodes/file_index",
    ];
    const PROVENANCE: [&str; 7] = [
        "kind",
        "case_id",
        "scene_digest",
        "policy",
        "planner",
        "attempt",
        "origin",
    ];
    let mut episodes: Vec<EpisodeMeta> = Vec::new();
    let mut frames = 0u64;
    let mut file_number = 0usize;
    while (episodes.len() as u64) < info.total_episodes {
        let (chunk, file) = chunk_file(file_number, info.chunks_size);
        let path = chunk_path(dir, "meta/episodes", chunk, file);
        if !path.is_file() {
            return Err(malformed(
                &path,
                format!(
                    "it is missing: info.json counts {} episodes, the files before it {}",
                    info.total_episodes,
                    episodes.len()
                ),
            ));
        }
        let file_schema = {
            let file = File::open(&path).map_err(|source| FileError::Io {
                action: "open",
                path: path.clone(),
                source,
            })?;
            ParquetRecordBatchReaderBuilder::try_new(file)
                .map_err(|e| malformed(&path, format!("it is not a readable parquet file: {e}")))?
                .schema()
                .clone()
        };
        let mut wanted: Vec<String> = COLUMNS.iter().map(|c| c.to_string()).collect();
        wanted.extend(
            PROVENANCE
                .iter()
                .map(|p| format!("provenance/{p}"))
                .filter(|c| file_schema.index_of(c).is_ok()),
        );
        let wanted: Vec<&str> = wanted.iter().map(String::as_str).collect();
        let (mut reader, schema) = reader(&path, &wanted, 4096)?;
        for name in COLUMNS.iter().filter(|c| **c != "tasks") {
            expect_type(&path, &schema, name, &DataType::Int64)?;
        }
        while let Some(batch) = next_batch(&path, &mut reader)? {
            let col = |name| ints(&path, &batch, name);
            let (index, length, data_chunk, data_file, from, to, meta_chunk, meta_file) = (
                col("episode_index")?,
                col("length")?,
                col("data/chunk_index")?,
                col("data/file_index")?,
                col("dataset_from_index")?,
                col("dataset_to_index")?,
                col("meta/episodes/chunk_index")?,
                col("meta/episodes/file_index")?,
            );
            let tasks = column(&path, &batch, "tasks")?;
            let tasks = tasks
                .as_list_opt::<i32>()
                .ok_or_else(|| malformed(&path, "column `tasks` is not a list"))?;
            let text =
                |p: &str, required| texts(&path, &batch, &format!("provenance/{p}"), required);
            let (kind, case_id, digest, policy, planner, origin) = (
                text("kind", true)?,
                text("case_id", true)?,
                text("scene_digest", true)?,
                text("policy", false)?,
                text("planner", false)?,
                text("origin", false)?,
            );
            let attempt: Vec<Option<i64>> = match batch.column_by_name("provenance/attempt") {
                Some(a) => a
                    .as_primitive_opt::<Int64Type>()
                    .ok_or_else(|| malformed(&path, "column `provenance/attempt` is not int64"))?
                    .iter()
                    .collect(),
                None => vec![None; batch.num_rows()],
            };
            for r in 0..batch.num_rows() {
                let e = episodes.len() as u64;
                let bad = |problem: String| malformed(&path, format!("episode {e}: {problem}"));
                if index[r] != e as i64 {
                    return Err(bad(format!("its episode_index is {}", index[r])));
                }
                if (meta_chunk[r], meta_file[r]) != (chunk as i64, file as i64) {
                    return Err(bad("its meta/episodes indices name another file".into()));
                }
                let len = u64::try_from(length[r]).unwrap_or(0);
                if len == 0 || len > MAX_EPISODE_FRAMES {
                    return Err(bad(format!(
                        "its length {} is not 1 to {MAX_EPISODE_FRAMES}",
                        length[r]
                    )));
                }
                if from[r] != frames as i64 || to[r] != (frames + len) as i64 {
                    return Err(bad(format!(
                        "it spans frames {}..{}, expected {frames}..{}",
                        from[r],
                        to[r],
                        frames + len
                    )));
                }
                let (Ok(dc), Ok(df)) = (
                    usize::try_from(data_chunk[r]),
                    usize::try_from(data_file[r]),
                ) else {
                    return Err(bad("its data file indices are negative".into()));
                };
                if df >= info.chunks_size {
                    return Err(bad(format!(
                        "its data file index {df} is not below chunks_size"
                    )));
                }
                let data_number = dc
                    .checked_mul(info.chunks_size)
                    .and_then(|n| n.checked_add(df))
                    .ok_or_else(|| bad("its data file indices are out of range".into()))?;
                let follows = match episodes.last() {
                    None => data_number == 0,
                    Some(p) => data_number == p.data_file || data_number == p.data_file + 1,
                };
                if !follows {
                    return Err(bad(
                        "its data file does not follow the previous episode's".into()
                    ));
                }
                let task = if tasks.is_null(r) {
                    None
                } else {
                    let list = tasks.value(r);
                    let list = list
                        .as_string_opt::<i32>()
                        .ok_or_else(|| bad("its tasks are not text".into()))?;
                    (!list.is_empty() && list.is_valid(0)).then(|| list.value(0).to_string())
                };
                let required = |v: &Option<String>| v.clone().unwrap_or_default();
                episodes.push(EpisodeMeta {
                    index: e,
                    length: len,
                    data_file: data_number,
                    from: frames,
                    task,
                    provenance: Provenance {
                        kind: required(&kind[r]),
                        case_id: required(&case_id[r]),
                        scene_digest: required(&digest[r]),
                        policy: policy[r].clone(),
                        planner: planner[r].clone(),
                        attempt: match attempt[r] {
                            None => None,
                            Some(a) => Some(
                                u32::try_from(a)
                                    .map_err(|_| bad(format!("its attempt {a} is out of range")))?,
                            ),
                        },
                        origin: origin[r].clone(),
                    },
                });
                frames += len;
                if episodes.len() as u64 > info.total_episodes {
                    return Err(bad(format!(
                        "info.json counts {} episodes",
                        info.total_episodes
                    )));
                }
            }
        }
        file_number += 1;
    }
    if frames != info.total_frames {
        return Err(malformed(
            &dir.join("meta/info.json"),
            format!(
                "it counts {} frames, the episodes {frames}",
                info.total_frames
            ),
        ));
    }
    Ok(episodes)
}

/// The episodes of one data file, in order.
fn read_data_file(
    path: &Path,
    spec: &DatasetSpec,
    layout: &Layout,
    tasks: &[String],
    episodes: &[EpisodeMeta],
    visit: &mut dyn FnMut(DatasetEpisode) -> Result<(), ExportError>,
) -> Result<(), ExportError> {
    let mut names: Vec<&str> = layout.vectors.iter().map(|v| v.key.as_str()).collect();
    names.extend(layout.images.iter().map(|i| i.key.as_str()));
    names.extend(INDEX_COLUMNS);
    let (mut reader, schema) = reader(path, &names, BATCH_ROWS)?;
    for v in &layout.vectors {
        expect_type(path, &schema, &v.key, &vector_type(v.dim()))?;
    }
    for i in &layout.images {
        expect_type(path, &schema, &i.key, &DataType::Struct(image_fields()))?;
    }
    expect_type(path, &schema, "timestamp", &DataType::Float32)?;
    for name in &INDEX_COLUMNS[1..] {
        expect_type(path, &schema, name, &DataType::Int64)?;
    }

    let mut current = 0usize;
    let mut steps: Vec<DatasetStep> = Vec::new();
    let mut task_index: Option<i64> = None;
    while let Some(batch) = next_batch(path, &mut reader)? {
        let frame_index = ints(path, &batch, "frame_index")?;
        let episode_index = ints(path, &batch, "episode_index")?;
        let index = ints(path, &batch, "index")?;
        let task_indices = ints(path, &batch, "task_index")?;
        let timestamps = column(path, &batch, "timestamp")?
            .as_primitive_opt::<Float32Type>()
            .ok_or_else(|| malformed(path, "column `timestamp` is not float32"))?;
        let vectors = layout
            .vectors
            .iter()
            .map(|v| vector_values(path, &batch, &v.key, v.dim()))
            .collect::<Result<Vec<_>, _>>()?;
        let images = layout
            .images
            .iter()
            .map(|i| {
                column(path, &batch, &i.key)?
                    .as_struct_opt()
                    .and_then(|s| s.column_by_name("bytes"))
                    .and_then(|b| b.as_binary_opt::<i32>().cloned())
                    .ok_or_else(|| malformed(path, format!("column `{}` is not an image", i.key)))
            })
            .collect::<Result<Vec<_>, _>>()?;

        for r in 0..batch.num_rows() {
            let Some(episode) = episodes.get(current) else {
                return Err(malformed(path, "it holds more rows than its episodes"));
            };
            let k = steps.len() as u64;
            let bad = |problem: String| {
                malformed(
                    path,
                    format!("episode {}, frame {k}: {problem}", episode.index),
                )
            };
            if episode_index[r] != episode.index as i64 {
                return Err(bad(format!("its episode_index is {}", episode_index[r])));
            }
            if frame_index[r] != k as i64 {
                return Err(bad(format!("its frame_index is {}", frame_index[r])));
            }
            if index[r] != (episode.from + k) as i64 {
                return Err(bad(format!(
                    "its index is {}, expected {} (indices must run on without gaps)",
                    index[r],
                    episode.from + k
                )));
            }
            match task_index {
                None => task_index = Some(task_indices[r]),
                Some(t) if t != task_indices[r] => {
                    return Err(bad("its task_index changes within the episode".into()));
                }
                Some(_) => {}
            }
            let expected = k as f64 / spec.fps;
            let ts = timestamps
                .is_valid(r)
                .then(|| f64::from(timestamps.value(r)));
            let close = ts.is_some_and(|ts| (ts - expected).abs() <= 1e-4_f64.max(expected * 1e-6));
            if !close {
                let ts = ts.map_or("missing".to_string(), |t| t.to_string());
                return Err(bad(format!("its timestamp is {ts}, expected {expected}")));
            }
            let mut step = DatasetStep {
                state: Vec::new(),
                environment_state: Vec::new(),
                action: Vec::new(),
                images: Vec::with_capacity(images.len()),
            };
            for (v, values) in layout.vectors.iter().zip(&vectors) {
                let row = values
                    .get(r * v.dim()..(r + 1) * v.dim())
                    .ok_or_else(|| bad(format!("`{}` is short", v.key)))?;
                *v.values_mut(&mut step) = row.to_vec();
            }
            for (camera, bytes) in layout.images.iter().zip(&images) {
                if bytes.is_null(r) {
                    return Err(bad(format!("`{}` has no image", camera.key)));
                }
                let png = bytes.value(r);
                if png_size(png) != Some((camera.width, camera.height)) {
                    return Err(bad(format!(
                        "`{}` is not a {}x{} PNG",
                        camera.key, camera.width, camera.height
                    )));
                }
                step.images.push(png.to_vec());
            }
            steps.push(step);

            if steps.len() as u64 == episode.length {
                let t = task_index.take().unwrap_or(-1);
                let task = usize::try_from(t)
                    .ok()
                    .and_then(|t| tasks.get(t))
                    .ok_or_else(|| bad(format!("its task_index {t} is not in tasks.parquet")))?;
                if let Some(listed) = &episode.task
                    && listed != task
                {
                    return Err(bad(format!(
                        "its task is \"{task}\", its episode metadata says \"{listed}\""
                    )));
                }
                let out = DatasetEpisode {
                    task: task.clone(),
                    provenance: episode.provenance.clone(),
                    steps: std::mem::take(&mut steps),
                };
                out.validate(spec)
                    .map_err(|e| malformed(path, e.to_string()))?;
                visit(out)?;
                current += 1;
            }
        }
    }
    if current < episodes.len() {
        return Err(malformed(
            path,
            format!(
                "it ends inside episode {}: the episode metadata promises more rows",
                episodes[current].index
            ),
        ));
    }
    Ok(())
}

/// The values of a float vector column of `dim` components, row after row.
fn vector_values(
    path: &Path,
    batch: &RecordBatch,
    key: &str,
    dim: usize,
) -> Result<Vec<f32>, ExportError> {
    let array = column(path, batch, key)?;
    if array.null_count() > 0 {
        return Err(malformed(
            path,
            format!("column `{key}` has missing values"),
        ));
    }
    let values = if dim == 1 {
        array.as_primitive_opt::<Float32Type>()
    } else {
        array
            .as_fixed_size_list_opt()
            .filter(|l| l.value_length() as usize == dim)
            .and_then(|l| l.values().as_primitive_opt::<Float32Type>())
    };
    let values = values
        .ok_or_else(|| malformed(path, format!("column `{key}` is not {dim} float32s a row")))?;
    if values.null_count() > 0 {
        return Err(malformed(
            path,
            format!("column `{key}` has missing components"),
        ));
    }
    // Slicing a fixed-size list slices its values, so they start at the first row.
    values
        .values()
        .get(..batch.num_rows() * dim)
        .map(<[f32]>::to_vec)
        .ok_or_else(|| malformed(path, format!("column `{key}` is short")))
}
