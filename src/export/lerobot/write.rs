//! Writing a LeRobot v3.0 dataset episode by episode.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Int64Array, RecordBatch, StringArray,
    StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;
use serde_json::{Value, json};

use super::meta::{MetaFiles, MetaRow, write_tasks};
use super::stats::{self, PixelHistogram, ScalarStats};
use super::{
    CODEBASE_VERSION, DATA_PATH, INDEX_COLUMNS, Layout, LerobotOptions, SPEC_FILE,
    VIDEO_FILES_SIZE_IN_MB, chunk_file, chunk_path, fps_json, png_size,
};
use crate::export::dataset::{
    DatasetEpisode, DatasetSpec, DatasetSummary, EpisodeSink, ExportError, FeatureStats,
    StatsAccumulator,
};
use crate::fsio::{self, FileError};
use crate::render::image::RgbImage;

/// Image bytes per record batch: arrow's binary arrays count bytes in `i32`, so an episode
/// with more PNG bytes than that is handed to the parquet writer in pieces.
const BATCH_IMAGE_BYTES: usize = 512 << 20;

/// A frame larger than this is refused: it cannot be a rendered camera frame, and a few of
/// them would overflow a batch.
const MAX_IMAGE_BYTES: usize = 256 << 20;

/// Start a LeRobot v3.0 dataset in the empty folder `dir` (see [`LerobotWriter`]).
pub fn create(
    dir: &Path,
    spec: &DatasetSpec,
    options: &LerobotOptions,
) -> Result<Box<dyn EpisodeSink>, ExportError> {
    Ok(Box::new(LerobotWriter::new(dir, spec, options)?))
}

/// Writes a LeRobot v3.0 dataset as episodes arrive: each episode becomes one row group
/// of the current data file (never split across files), its metadata row is buffered a few
/// hundred at a time, and what depends on every episode (`info.json`, `stats.json`,
/// `tasks.parquet`) is written by [`EpisodeSink::finish`]. Memory holds the episode being
/// written and the low-dimensional values the statistics need, no earlier episode's images.
///
/// An episode refused by [`EpisodeSink::push`] because it does not fit the spec leaves the
/// writer usable; after a failed write the writer refuses everything.
pub struct LerobotWriter {
    dir: PathBuf,
    spec: DatasetSpec,
    layout: Layout,
    options: LerobotOptions,
    data_schema: SchemaRef,
    data: Option<OpenFile>,
    data_files: usize,
    meta: MetaFiles,
    tasks: Vec<String>,
    task_ids: HashMap<String, i64>,
    episodes: u64,
    frames: u64,
    vectors: Vec<StatsAccumulator>,
    images: Vec<PixelHistogram>,
    scalars: Vec<ScalarStats>,
    broken: bool,
}

/// A parquet file being written.
pub(super) struct OpenFile {
    pub(super) writer: ArrowWriter<BufWriter<File>>,
    pub(super) path: PathBuf,
    pub(super) chunk: usize,
    pub(super) file: usize,
    pub(super) rows: u64,
}

impl OpenFile {
    pub(super) fn create(
        path: PathBuf,
        chunk: usize,
        file: usize,
        schema: SchemaRef,
        props: WriterProperties,
    ) -> Result<OpenFile, ExportError> {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|source| FileError::Io {
                action: "create the folder",
                path: parent.to_path_buf(),
                source,
            })?;
        }
        let file_handle = File::create(&path).map_err(|source| FileError::Io {
            action: "create",
            path: path.clone(),
            source,
        })?;
        let writer = ArrowWriter::try_new(BufWriter::new(file_handle), schema, Some(props))
            .map_err(|e| encode(&path, e))?;
        Ok(OpenFile {
            writer,
            path,
            chunk,
            file,
            rows: 0,
        })
    }

    pub(super) fn write(&mut self, batch: &RecordBatch) -> Result<(), ExportError> {
        self.writer
            .write(batch)
            .map_err(|e| encode(&self.path, e))?;
        self.rows += batch.num_rows() as u64;
        Ok(())
    }

    /// End the row group, so [`OpenFile::size`] counts it.
    pub(super) fn flush(&mut self) -> Result<(), ExportError> {
        self.writer.flush().map_err(|e| encode(&self.path, e))
    }

    pub(super) fn size(&self) -> u64 {
        self.writer.bytes_written() as u64
    }

    pub(super) fn close(self) -> Result<(), ExportError> {
        let path = self.path;
        let io = |action, source| FileError::Io {
            action,
            path: path.clone(),
            source,
        };
        let out = self.writer.into_inner().map_err(|e| encode(&path, e))?;
        let file = out.into_inner().map_err(|e| io("write", e.into_error()))?;
        file.sync_all().map_err(|e| io("sync", e))?;
        Ok(())
    }
}

pub(super) fn encode(path: &Path, e: impl std::fmt::Display) -> ExportError {
    ExportError::Encode {
        what: format!("`{}`", path.display()),
        message: e.to_string(),
    }
}

/// Uncompressed (PNG dominates and is compressed already), no dictionaries (frames do not
/// repeat), no statistics for the image columns (min/max of PNG bytes help no query).
pub(super) fn properties(no_stats: &[&str]) -> WriterProperties {
    let mut props = WriterProperties::builder()
        .set_compression(Compression::UNCOMPRESSED)
        .set_dictionary_enabled(false)
        .set_created_by(format!("vlamotor {}", env!("CARGO_PKG_VERSION")));
    for key in no_stats {
        for leaf in ["bytes", "path"] {
            props = props.set_column_statistics_enabled(
                ColumnPath::new(vec![key.to_string(), leaf.to_string()]),
                EnabledStatistics::None,
            );
        }
    }
    props.build()
}

/// The arrow type of a float vector column: HF `datasets` stores a one-component
/// `Sequence` as a plain value (LeRobot's shape `[1]`), longer ones as fixed-size lists.
pub(super) fn vector_type(dim: usize) -> DataType {
    if dim == 1 {
        DataType::Float32
    } else {
        DataType::FixedSizeList(
            Arc::new(Field::new_list_field(DataType::Float32, true)),
            dim as i32,
        )
    }
}

/// HF `datasets`' `Image` storage: the encoded file and the name it came from.
pub(super) fn image_fields() -> Fields {
    Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ])
}

fn data_schema(layout: &Layout) -> SchemaRef {
    let mut fields = Vec::new();
    for v in &layout.vectors {
        fields.push(Field::new(v.key.as_str(), vector_type(v.dim()), true));
    }
    for i in &layout.images {
        fields.push(Field::new(
            i.key.as_str(),
            DataType::Struct(image_fields()),
            true,
        ));
    }
    for name in INDEX_COLUMNS {
        let t = if name == "timestamp" {
            DataType::Float32
        } else {
            DataType::Int64
        };
        fields.push(Field::new(name, t, true));
    }
    let metadata = HashMap::from([("huggingface".to_string(), layout.hf_features().to_string())]);
    Arc::new(Schema::new_with_metadata(fields, metadata))
}

/// The features with statistics, in column order, and whether each is an image.
pub(super) fn stats_features(layout: &Layout) -> Vec<(String, bool)> {
    layout
        .vectors
        .iter()
        .map(|v| (v.key.clone(), false))
        .chain(layout.images.iter().map(|i| (i.key.clone(), true)))
        .chain(INDEX_COLUMNS.iter().map(|n| (n.to_string(), false)))
        .collect()
}

impl LerobotWriter {
    /// Start a dataset of `spec` in the empty folder `dir`.
    pub fn new(
        dir: &Path,
        spec: &DatasetSpec,
        options: &LerobotOptions,
    ) -> Result<LerobotWriter, ExportError> {
        let layout = Layout::new(spec).map_err(|problem| ExportError::Encode {
            what: "a LeRobot dataset".into(),
            message: format!("its spec does not work: {problem}"),
        })?;
        let meta = MetaFiles::new(dir, &layout, options);
        Ok(LerobotWriter {
            dir: dir.to_path_buf(),
            spec: spec.clone(),
            data_schema: data_schema(&layout),
            vectors: layout
                .vectors
                .iter()
                .map(|v| StatsAccumulator::new(v.dim()))
                .collect(),
            images: vec![PixelHistogram::default(); layout.images.len()],
            scalars: vec![ScalarStats::default(); INDEX_COLUMNS.len()],
            layout,
            options: options.clone(),
            data: None,
            data_files: 0,
            meta,
            tasks: Vec::new(),
            task_ids: HashMap::new(),
            episodes: 0,
            frames: 0,
            broken: false,
        })
    }

    /// Refuse episodes that do not fit (before anything is written), and decode the frames
    /// the image statistics sample (so a bad PNG is refused too).
    fn check(&self, episode: &DatasetEpisode) -> Result<Vec<PixelHistogram>, ExportError> {
        episode.validate(&self.spec)?;
        let bad = |problem: String| ExportError::BadEpisode {
            episode: episode.provenance.case_id.clone(),
            problem,
        };
        for (k, step) in episode.steps.iter().enumerate() {
            for (png, camera) in step.images.iter().zip(&self.spec.cameras) {
                if png.len() > MAX_IMAGE_BYTES {
                    return Err(bad(format!(
                        "step {k}: the {} frame is {} bytes, more than a camera frame can be",
                        camera.name,
                        png.len()
                    )));
                }
                match png_size(png) {
                    Some(size) if size == (camera.width, camera.height) => {}
                    Some((w, h)) => {
                        return Err(bad(format!(
                            "step {k}: the {} frame is {w}x{h}, the dataset's {}x{}",
                            camera.name, camera.width, camera.height
                        )));
                    }
                    None => {
                        return Err(bad(format!(
                            "step {k}: the {} frame is not a PNG",
                            camera.name
                        )));
                    }
                }
            }
        }
        let mut histograms = vec![PixelHistogram::default(); self.layout.images.len()];
        for k in stats::sample_frames(episode.steps.len()) {
            for (c, histogram) in histograms.iter_mut().enumerate() {
                let image = RgbImage::from_png(&episode.steps[k].images[c]).map_err(|e| {
                    bad(format!(
                        "step {k}: the {} frame does not decode: {e}",
                        self.spec.cameras[c].name
                    ))
                })?;
                histogram.add(&image);
            }
        }
        Ok(histograms)
    }

    fn task_index(&mut self, task: &str) -> i64 {
        if let Some(&i) = self.task_ids.get(task) {
            return i;
        }
        let i = self.tasks.len() as i64;
        self.tasks.push(task.to_string());
        self.task_ids.insert(task.to_string(), i);
        i
    }

    /// The data file the next episode (`bytes` estimated) goes into, rolling to a new one
    /// when the current one would pass the size limit.
    fn data_file(&mut self, bytes: u64) -> Result<&mut OpenFile, ExportError> {
        let limit = self.options.file_size_limit;
        let open = match self.data.take() {
            Some(open) if open.rows == 0 || open.size() + bytes <= limit => open,
            full => {
                if let Some(full) = full {
                    full.close()?;
                }
                let (chunk, file) = chunk_file(self.data_files, self.options.chunks_size);
                let path = chunk_path(&self.dir, "data", chunk, file);
                let keys: Vec<&str> = self.layout.images.iter().map(|i| i.key.as_str()).collect();
                let open = OpenFile::create(
                    path,
                    chunk,
                    file,
                    self.data_schema.clone(),
                    properties(&keys),
                )?;
                self.data_files += 1;
                open
            }
        };
        Ok(self.data.insert(open))
    }

    /// The record batch of steps `range` of an episode.
    fn batch(
        &self,
        episode: &DatasetEpisode,
        range: std::ops::Range<usize>,
        episode_index: i64,
        first_index: i64,
        task_index: i64,
    ) -> Result<RecordBatch, String> {
        let steps = &episode.steps[range.clone()];
        let mut columns: Vec<ArrayRef> = Vec::new();
        for v in &self.layout.vectors {
            let values: Vec<f32> = steps.iter().flat_map(|s| v.values(s)).copied().collect();
            let values = Arc::new(Float32Array::from(values));
            if v.dim() == 1 {
                columns.push(values);
            } else {
                let field = Arc::new(Field::new_list_field(DataType::Float32, true));
                let list = FixedSizeListArray::try_new(field, v.dim() as i32, values, None)
                    .map_err(|e| e.to_string())?;
                columns.push(Arc::new(list));
            }
        }
        for c in 0..self.layout.images.len() {
            let bytes = BinaryArray::from_iter_values(steps.iter().map(|s| &s.images[c]));
            let path = StringArray::new_null(steps.len());
            let images =
                StructArray::try_new(image_fields(), vec![Arc::new(bytes), Arc::new(path)], None)
                    .map_err(|e| e.to_string())?;
            columns.push(Arc::new(images));
        }
        let frames = range.clone().map(|k| k as i64);
        columns.push(Arc::new(Float32Array::from_iter_values(
            range.clone().map(|k| (k as f64 / self.spec.fps) as f32),
        )));
        columns.push(Arc::new(Int64Array::from_iter_values(frames.clone())));
        columns.push(Arc::new(Int64Array::from_iter_values(
            range.clone().map(|_| episode_index),
        )));
        columns.push(Arc::new(Int64Array::from_iter_values(
            frames.map(|k| first_index + k),
        )));
        columns.push(Arc::new(Int64Array::from_iter_values(
            range.map(|_| task_index),
        )));
        RecordBatch::try_new(self.data_schema.clone(), columns).map_err(|e| e.to_string())
    }

    fn write_episode(
        &mut self,
        episode: &DatasetEpisode,
        histograms: Vec<PixelHistogram>,
    ) -> Result<(), ExportError> {
        let n = episode.steps.len();
        let episode_index = self.episodes as i64;
        let first_index = self.frames as i64;
        let task_index = self.task_index(&episode.task);
        let row_bytes: usize = self
            .layout
            .vectors
            .iter()
            .map(|v| 4 * v.dim())
            .sum::<usize>()
            + 36;
        let image_bytes: Vec<usize> = episode
            .steps
            .iter()
            .map(|s| s.images.iter().map(Vec::len).sum())
            .collect();
        let estimate = (image_bytes.iter().sum::<usize>() + n * row_bytes) as u64;

        // Pieces of at most BATCH_IMAGE_BYTES of images (at least one step each).
        let mut pieces = Vec::new();
        let (mut start, mut bytes) = (0, 0);
        for (k, b) in image_bytes.iter().enumerate() {
            if k > start && bytes + b > BATCH_IMAGE_BYTES {
                pieces.push(start..k);
                (start, bytes) = (k, 0);
            }
            bytes += b;
        }
        pieces.push(start..n);

        let batches = pieces
            .into_iter()
            .map(|range| self.batch(episode, range, episode_index, first_index, task_index))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| ExportError::Encode {
                what: format!("episode {episode_index}"),
                message: e,
            })?;
        let open = self.data_file(estimate)?;
        for batch in &batches {
            open.write(batch)?;
        }
        open.flush()?;
        let (data_chunk, data_file) = (open.chunk, open.file);
        drop(batches);

        // Statistics: this episode's for its metadata row, and the dataset's.
        let mut episode_stats: Vec<Option<FeatureStats>> = Vec::new();
        for (v, global) in self.layout.vectors.iter().zip(&mut self.vectors) {
            let mut mine = StatsAccumulator::new(v.dim());
            for step in &episode.steps {
                mine.push(v.values(step));
                global.push(v.values(step));
            }
            episode_stats.push(mine.stats());
        }
        for (mine, global) in histograms.iter().zip(&mut self.images) {
            episode_stats.push(mine.stats());
            global.merge(mine);
        }
        let mut scalars = vec![ScalarStats::default(); INDEX_COLUMNS.len()];
        for k in 0..n {
            let values = [
                f64::from((k as f64 / self.spec.fps) as f32),
                k as f64,
                episode_index as f64,
                (first_index + k as i64) as f64,
                task_index as f64,
            ];
            for ((mine, global), v) in scalars.iter_mut().zip(&mut self.scalars).zip(values) {
                mine.push(v);
                global.push(v);
            }
        }
        episode_stats.extend(scalars.iter().map(ScalarStats::stats));

        self.meta.push(MetaRow {
            episode_index,
            task: episode.task.clone(),
            length: n as i64,
            data_chunk: data_chunk as i64,
            data_file: data_file as i64,
            from: first_index,
            to: first_index + n as i64,
            stats: episode_stats,
            meta_chunk: 0,
            meta_file: 0,
            provenance: episode.provenance.clone(),
        })?;
        self.episodes += 1;
        self.frames += n as u64;
        Ok(())
    }

    fn finish_files(mut self) -> Result<DatasetSummary, ExportError> {
        if let Some(open) = self.data.take() {
            open.close()?;
        }
        self.meta.finish()?;
        write_tasks(&self.dir.join("meta/tasks.parquet"), &self.tasks)?;

        let features = stats_features(&self.layout);
        let all_stats = self
            .vectors
            .iter()
            .map(StatsAccumulator::stats)
            .chain(self.images.iter().map(PixelHistogram::stats))
            .chain(self.scalars.iter().map(ScalarStats::stats));
        let mut stats_json = serde_json::Map::new();
        for ((key, image), s) in features.iter().zip(all_stats) {
            if let Some(s) = s {
                stats_json.insert(key.clone(), stats::to_json(&s, *image));
            }
        }
        write_json(
            &self.dir.join("meta/stats.json"),
            &Value::Object(stats_json),
        )?;

        let mib = 1u64 << 20;
        let splits = if self.episodes == 0 {
            json!({})
        } else {
            json!({"train": format!("0:{}", self.episodes)})
        };
        let info = json!({
            "codebase_version": CODEBASE_VERSION,
            "robot_type": self.spec.robot_type,
            "total_episodes": self.episodes,
            "total_frames": self.frames,
            "total_tasks": self.tasks.len(),
            "chunks_size": self.options.chunks_size.max(1),
            // LeRobot wants a positive whole number of MiB.
            "data_files_size_in_mb": self.options.file_size_limit.div_ceil(mib).max(1),
            "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
            "fps": fps_json(self.spec.fps),
            "splits": splits,
            "data_path": DATA_PATH,
            "video_path": null,
            "features": self.layout.info_features(),
        });
        write_json(&self.dir.join("meta/info.json"), &info)?;
        let spec = serde_json::to_value(&self.spec).map_err(|e| ExportError::Encode {
            what: "the dataset spec".into(),
            message: e.to_string(),
        })?;
        write_json(&self.dir.join(SPEC_FILE), &spec)?;
        Ok(DatasetSummary {
            episodes: self.episodes as usize,
            frames: self.frames as usize,
            tasks: self.tasks.len(),
            files: self.data_files,
        })
    }
}

impl EpisodeSink for LerobotWriter {
    fn push(&mut self, episode: &DatasetEpisode) -> Result<(), ExportError> {
        if self.broken {
            return Err(broken(&self.dir));
        }
        let histograms = self.check(episode)?;
        let result = self.write_episode(episode, histograms);
        self.broken = result.is_err();
        result
    }

    fn finish(self: Box<Self>) -> Result<DatasetSummary, ExportError> {
        if self.broken {
            return Err(broken(&self.dir));
        }
        self.finish_files()
    }
}

fn broken(dir: &Path) -> ExportError {
    ExportError::Encode {
        what: format!("`{}`", dir.display()),
        message: "an earlier write failed; the dataset is incomplete, export it again".into(),
    }
}

fn write_json(path: &Path, value: &Value) -> Result<(), ExportError> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|source| FileError::Io {
            action: "create the folder",
            path: parent.to_path_buf(),
            source,
        })?;
    }
    let mut text = serde_json::to_string_pretty(value).map_err(|e| encode(path, e))?;
    text.push('\n');
    Ok(fsio::write_atomic(path, text.as_bytes())?)
}
