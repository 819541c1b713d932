//! Reading a dataset back: the spec from `vlamotor.json`, the shards `dataset_info.json`
//! lists, every record's checksums, and the episodes rebuilt from their Examples. The input
//! is untrusted: sizes are bounded and every problem is an error naming the file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use prost::Message as _;
use serde_json::Value;

use super::proto::{Example, FRAME_OVERHEAD, Feature, Kind, masked_crc};
use super::{FeaturePaths, SPEC_FILE, SPLIT, feature_paths, shard_name};
use crate::export::dataset::{DatasetEpisode, DatasetSpec, DatasetStep, ExportError, Provenance};
use crate::fsio::{FileError, read_text};

/// The largest record read: an episode of a few thousand rendered steps is far smaller, and
/// a corrupt length must not make the reader allocate without bound.
const MAX_RECORD: u64 = 1 << 30;
/// The largest JSON metadata file read.
const MAX_JSON: u64 = 64 << 20;

fn malformed(path: &Path, problem: impl Into<String>) -> ExportError {
    ExportError::Malformed {
        path: path.to_path_buf(),
        format: "RLDS",
        problem: problem.into(),
    }
}

fn read_json(dir: &Path, file: &str) -> Result<Value, ExportError> {
    let path = dir.join(file);
    if !path.is_file() {
        return Err(malformed(dir, format!("it has no `{file}`")));
    }
    let text = read_text(&path, MAX_JSON)?;
    serde_json::from_str(&text).map_err(|e| malformed(&path, e.to_string()))
}

/// The [`DatasetSpec`] of the RLDS dataset in `dir`, from its `vlamotor.json`.
pub fn read_spec(dir: &Path) -> Result<DatasetSpec, ExportError> {
    let value = read_json(dir, SPEC_FILE)?;
    let spec: DatasetSpec = serde_json::from_value(value)
        .map_err(|e| malformed(&dir.join(SPEC_FILE), e.to_string()))?;
    feature_paths(&spec).map_err(|e| malformed(&dir.join(SPEC_FILE), e.to_string()))?;
    Ok(spec)
}

/// Read the RLDS dataset in `dir`: every episode of every shard, in order, is handed to
/// `visit` (whose error stops the reading and is returned). Returns the dataset's spec.
pub fn read(
    dir: &Path,
    mut visit: impl FnMut(DatasetEpisode) -> Result<(), ExportError>,
) -> Result<DatasetSpec, ExportError> {
    let spec = read_spec(dir)?;
    let paths = feature_paths(&spec).map_err(|e| malformed(dir, e.to_string()))?;
    let (name, lengths) = shards(dir)?;
    let count = lengths.len();
    for (index, expected) in lengths.into_iter().enumerate() {
        let path = dir.join(shard_name(&name, index, count));
        let mut found = 0u64;
        read_records(&path, |offset, data| {
            let at =
                |problem: String| malformed(&path, format!("record at byte {offset}: {problem}"));
            let example = Example::decode(data.as_slice())
                .map_err(|e| at(format!("not a tf.train.Example ({e})")))?;
            let episode = episode(&spec, &paths, example).map_err(at)?;
            found += 1;
            visit(episode)
        })?;
        if found != expected {
            return Err(malformed(
                &path,
                format!("it holds {found} episodes, dataset_info.json says {expected}"),
            ));
        }
    }
    Ok(spec)
}

/// The dataset name shards are named by, and the episodes per shard of the train split.
fn shards(dir: &Path) -> Result<(String, Vec<u64>), ExportError> {
    let info = read_json(dir, "dataset_info.json")?;
    let bad = |problem: &str| malformed(&dir.join("dataset_info.json"), problem);
    let name = info
        .get("name")
        .and_then(Value::as_str)
        .ok_or_else(|| bad("it names no dataset"))?;
    // The name becomes part of file names; it must not reach outside the folder.
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        return Err(bad("its dataset name is not a file name"));
    }
    let split = info
        .get("splits")
        .and_then(Value::as_array)
        .and_then(|splits| {
            splits
                .iter()
                .find(|s| s.get("name").and_then(Value::as_str) == Some(SPLIT))
        })
        .ok_or_else(|| bad("it has no `train` split"))?;
    if let Some(template) = split.get("filepathTemplate")
        && template.as_str() != Some("{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}")
    {
        return Err(bad(
            "its shards are not named `{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}`",
        ));
    }
    let lengths = split
        .get("shardLengths")
        .and_then(Value::as_array)
        .ok_or_else(|| bad("its train split has no shard lengths"))?
        .iter()
        .map(|n| match n {
            // The proto's JSON form writes int64 as a string.
            Value::String(s) => s.parse::<u64>().ok(),
            other => other.as_u64(),
        })
        .collect::<Option<Vec<u64>>>()
        .ok_or_else(|| bad("a shard length is not a count"))?;
    if lengths.len() > 99_999 {
        return Err(bad("it lists more shards than five digits can number"));
    }
    Ok((name.to_string(), lengths))
}

/// Every record of the TFRecord file at `path`, with its byte offset, after checking both of
/// its checksums.
pub(super) fn read_records(
    path: &Path,
    mut each: impl FnMut(u64, Vec<u8>) -> Result<(), ExportError>,
) -> Result<(), ExportError> {
    let io = |action: &'static str| {
        move |source| {
            ExportError::File(FileError::Io {
                action,
                path: path.to_path_buf(),
                source,
            })
        }
    };
    if !path.is_file() {
        return Err(malformed(path, "the shard is missing"));
    }
    let file = File::open(path).map_err(io("open"))?;
    let size = file.metadata().map_err(io("inspect"))?.len();
    let mut input = BufReader::new(file);
    let mut offset = 0u64;
    while offset < size {
        let at = |problem: &str| malformed(path, format!("record at byte {offset}: {problem}"));
        if size - offset < 12 {
            return Err(at("the file ends inside the record's header (truncated?)"));
        }
        let mut header = [0u8; 12];
        input.read_exact(&mut header).map_err(io("read"))?;
        let (length, crc) = header.split_at(8);
        if masked_crc(length) != u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]) {
            return Err(at("the checksum of its length does not match (corrupt)"));
        }
        let length = u64::from_le_bytes(length.try_into().map_err(|_| at("a malformed length"))?);
        if length > MAX_RECORD {
            return Err(at(&format!(
                "it claims {length} bytes, over the 1 GiB limit"
            )));
        }
        if size - offset - 12 < length + 4 {
            return Err(at("the file ends inside the record (truncated?)"));
        }
        let mut data = vec![0u8; length as usize];
        input.read_exact(&mut data).map_err(io("read"))?;
        let mut crc = [0u8; 4];
        input.read_exact(&mut crc).map_err(io("read"))?;
        if masked_crc(&data) != u32::from_le_bytes(crc) {
            return Err(at("the checksum of its data does not match (corrupt)"));
        }
        each(offset, data)?;
        offset += length + FRAME_OVERHEAD;
    }
    Ok(())
}

/// The features of one Example, taken out by name and kind.
struct Taken(BTreeMap<String, Feature>);

impl Taken {
    fn take(&mut self, name: &str) -> Result<Kind, String> {
        self.0
            .remove(name)
            .and_then(|f| f.kind)
            .ok_or_else(|| format!("feature `{name}` is missing"))
    }

    fn ints(&mut self, name: &str, n: usize) -> Result<Vec<i64>, String> {
        match self.take(name)? {
            Kind::Ints(l) if l.value.len() == n => Ok(l.value),
            Kind::Ints(l) => Err(format!("`{name}` holds {} values, not {n}", l.value.len())),
            _ => Err(format!("`{name}` is not an int64 list")),
        }
    }

    fn floats(&mut self, name: &str, n: usize) -> Result<Vec<f32>, String> {
        match self.take(name)? {
            Kind::Floats(l) if l.value.len() == n => Ok(l.value),
            Kind::Floats(l) => Err(format!("`{name}` holds {} values, not {n}", l.value.len())),
            _ => Err(format!("`{name}` is not a float list")),
        }
    }

    fn bytes(&mut self, name: &str, n: usize) -> Result<Vec<Vec<u8>>, String> {
        match self.take(name)? {
            Kind::Bytes(l) if l.value.len() == n => Ok(l.value),
            Kind::Bytes(l) => Err(format!("`{name}` holds {} values, not {n}", l.value.len())),
            _ => Err(format!("`{name}` is not a bytes list")),
        }
    }

    fn text(&mut self, name: &str) -> Result<String, String> {
        let mut value = self.bytes(name, 1)?;
        String::from_utf8(value.pop().unwrap_or_default())
            .map_err(|_| format!("`{name}` is not UTF-8 text"))
    }

    fn optional_text(&mut self, name: &str) -> Result<Option<String>, String> {
        Ok(Some(self.text(name)?).filter(|s| !s.is_empty()))
    }
}

/// The episode an Example holds, or what is wrong with it.
pub(super) fn episode(
    spec: &DatasetSpec,
    paths: &FeaturePaths,
    example: Example,
) -> Result<DatasetEpisode, String> {
    let mut f = Taken(example.features.unwrap_or_default().feature);
    let n = match f.take("steps/is_first")? {
        Kind::Ints(l) => {
            let n = l.value.len();
            if n == 0 {
                return Err("the episode has no steps".into());
            }
            if l.value
                .iter()
                .enumerate()
                .any(|(k, &v)| v != i64::from(k == 0))
            {
                return Err("`steps/is_first` is not true on the first step alone".into());
            }
            n
        }
        _ => return Err("`steps/is_first` is not an int64 list".into()),
    };
    let is_last = f.ints("steps/is_last", n)?;
    if is_last
        .iter()
        .enumerate()
        .any(|(k, &v)| v != i64::from(k + 1 == n))
    {
        return Err("`steps/is_last` is not true on the last step alone".into());
    }
    f.ints("steps/is_terminal", n)?;
    f.floats("steps/reward", n)?;
    f.floats("steps/discount", n)?;
    let mut instructions = f.bytes("steps/language_instruction", n)?;
    if instructions.windows(2).any(|w| w[0] != w[1]) {
        return Err("the steps' language instructions differ".into());
    }
    let task = String::from_utf8(instructions.pop().unwrap_or_default())
        .map_err(|_| "the language instruction is not UTF-8 text".to_string())?;

    let (ds, de, da) = (
        spec.state_names.len(),
        spec.environment_names.len(),
        spec.action_names.len(),
    );
    let state = f.floats(&paths.state, n.saturating_mul(ds))?;
    let environment = f.floats(&paths.environment_state, n.saturating_mul(de))?;
    let action = f.floats(&paths.action, n.saturating_mul(da))?;
    let mut cameras = paths
        .cameras
        .iter()
        .map(|path| f.bytes(path, n).map(Vec::into_iter))
        .collect::<Result<Vec<_>, _>>()?;
    let chunk =
        |v: &[f32], d: usize, k: usize| v.get(k * d..(k + 1) * d).unwrap_or_default().to_vec();
    let steps = (0..n)
        .map(|k| DatasetStep {
            state: chunk(&state, ds, k),
            environment_state: chunk(&environment, de, k),
            action: chunk(&action, da, k),
            images: cameras
                .iter_mut()
                .map(|images| images.next().unwrap_or_default())
                .collect(),
        })
        .collect();

    let attempt = match f.ints("episode_metadata/attempt", 1)?.first() {
        None | Some(0) => None,
        Some(&a) => {
            Some(u32::try_from(a).map_err(|_| format!("repair attempt {a} is out of range"))?)
        }
    };
    let provenance = Provenance {
        kind: f.text("episode_metadata/kind")?,
        case_id: f.text("episode_metadata/case_id")?,
        scene_digest: f.text("episode_metadata/scene_digest")?,
        policy: f.optional_text("episode_metadata/policy")?,
        planner: f.optional_text("episode_metadata/planner")?,
        attempt,
        origin: f.optional_text("episode_metadata/origin")?,
    };
    let episode = DatasetEpisode {
        task,
        provenance,
        steps,
    };
    episode.validate(spec).map_err(|e| e.to_string())?;
    Ok(episode)
}
