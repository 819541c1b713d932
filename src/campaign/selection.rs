//! Test selection on a campaign: the candidates are a runs folder's records (their first
//! latents and actions), the training set is the dataset `train-policy --dataset` wrote, and
//! strategies are scored by the pool's real outcomes.
//!
//! `vlamotor select RUNS`, `vlamotor select-eval` and the pipeline all read through
//! [`RunInputs`], so a mixture of policies or an out-of-date training set is refused in one
//! place.

use std::collections::BTreeSet;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::learned::{DATASET_ACTIONS, DATASET_LATENTS, DATASET_META, DatasetMeta, target};
use super::record::{
    COVERAGE_VERSION, RunFolderError, RunRecord, coverage_cells, read_nonempty_run_folder,
};
use crate::fsio::{self, FileError};
use crate::select::{
    self, Actions, ArrayFile, Budget, FeatureData, FeatureMatrix, Params, Request, SelectError,
    Strategy,
};

/// Why selection on a runs folder could not start.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum SelectionError {
    /// A file could not be read.
    #[error(transparent)]
    #[diagnostic(transparent)]
    File(#[from] FileError),
    /// The runs folder does not read.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Runs(#[from] RunFolderError),
    /// The arrays or the request are not usable.
    #[error(transparent)]
    #[diagnostic(transparent)]
    Select(#[from] SelectError),
    /// Records of two policies: their latents live in two spaces.
    #[error(
        "{} mixes the records of policy {first} (case `{first_id}`) and {other} (case `{other_id}`)",
        dir.display()
    )]
    #[diagnostic(
        code(selection::mixed_policies),
        help("keep one runs folder per policy (and per pool)")
    )]
    MixedPolicies {
        /// The folder.
        dir: PathBuf,
        /// The first record's policy and version.
        first: String,
        /// Its case.
        first_id: String,
        /// The other policy and version.
        other: String,
        /// Its case.
        other_id: String,
    },
    /// A record has no latent or no first action.
    #[error("run record `{id}` has no latent or no first action")]
    #[diagnostic(
        code(selection::no_latent),
        help("test with a policy that exposes latents (`--policy learned`)")
    )]
    NoLatent {
        /// The case.
        id: String,
    },
    /// Latents of different sizes.
    #[error("run record `{id}` has a {found}-D latent, the others {expected}-D")]
    #[diagnostic(code(selection::latent_size))]
    LatentSize {
        /// The case.
        id: String,
        /// Its size.
        found: usize,
        /// The others'.
        expected: usize,
    },
    /// The training set's description does not read or does not fit its arrays.
    #[error("{}: {problem}", path.display())]
    #[diagnostic(
        code(selection::dataset),
        help("write the dataset with `vlamotor train-policy POOL -o W --dataset DS`")
    )]
    BadDataset {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// `--train builtin` for records of a policy that has no training set built in.
    #[error(
        "the built-in training set belongs to policy version {builtin}, the records are of version {version}"
    )]
    #[diagnostic(
        code(selection::no_builtin),
        help(
            "`--train builtin` is the embedded `learned-vision` policy's training set; for other weights give the folder `vlamotor train-policy --dataset DIR` wrote"
        )
    )]
    NoBuiltinTrainingSet {
        /// The records' policy version.
        version: String,
        /// The built-in set's.
        builtin: String,
    },
    /// The records are of another policy version than the training set.
    #[error(
        "record `{id}` is of policy version {found}, but {} holds the latents of {expected}",
        dataset.display()
    )]
    #[diagnostic(
        code(selection::version),
        help(
            "test with the weights the dataset was written with: `vlamotor test POOL --policy learned --weights W`"
        )
    )]
    VersionMismatch {
        /// The case.
        id: String,
        /// Its policy version.
        found: String,
        /// The training set.
        dataset: PathBuf,
        /// The dataset's policy version.
        expected: String,
    },
    /// A record without a TCP path cannot be scored for coverage.
    #[error("record `{id}` has no TCP path, so coverage cannot be scored")]
    #[diagnostic(
        code(selection::no_tcp_path),
        help("run the pool again with `vlamotor test` (records now keep the TCP path)")
    )]
    NoTcpPath {
        /// The case.
        id: String,
    },
}

/// What `--train` takes to mean the training set installed with the embedded policy.
pub const BUILTIN_TRAINING_SET: &str = "builtin";

/// A training set's description and arrays, from a folder or built in.
struct TrainingArrays {
    meta: DatasetMeta,
    latents: ArrayFile,
    actions: ArrayFile,
    latents_path: PathBuf,
    actions_path: PathBuf,
}

impl TrainingArrays {
    /// The folder `train` wrote by `train-policy --dataset`.
    fn read(train: &Path) -> Result<TrainingArrays, SelectionError> {
        let meta_path = train.join(DATASET_META);
        let meta: DatasetMeta = serde_json::from_str(&fsio::read_text(&meta_path, 1 << 20)?)
            .map_err(|e| SelectionError::BadDataset {
                path: meta_path.clone(),
                problem: format!("not a dataset description: {e}"),
            })?;
        let latents_path = train.join(DATASET_LATENTS);
        let actions_path = train.join(DATASET_ACTIONS);
        Ok(TrainingArrays {
            meta,
            latents: ArrayFile::open(&latents_path, None)?,
            actions: ArrayFile::open(&actions_path, None)?,
            latents_path,
            actions_path,
        })
    }

    /// The training set installed with the embedded policy whose version is `version`.
    fn builtin(version: &str) -> Result<TrainingArrays, SelectionError> {
        let set = super::vision::builtin_training_set().map_err(|problem| {
            SelectionError::BadDataset {
                path: PathBuf::from(BUILTIN_TRAINING_SET),
                problem,
            }
        })?;
        if set.meta.policy_version != version {
            return Err(SelectionError::NoBuiltinTrainingSet {
                version: version.to_string(),
                builtin: set.meta.policy_version,
            });
        }
        let origin = |name: &str| PathBuf::from(format!("{BUILTIN_TRAINING_SET}/{name}"));
        let (latents_path, actions_path) = (origin(DATASET_LATENTS), origin(DATASET_ACTIONS));
        Ok(TrainingArrays {
            latents: ArrayFile::from_bytes(&latents_path, set.latents, None)?,
            actions: ArrayFile::from_bytes(&actions_path, set.actions, None)?,
            meta: set.meta,
            latents_path,
            actions_path,
        })
    }
}

/// What selection on run records reads: the records (sorted by id), their first latents and
/// predicted actions, and the policy's training set.
pub struct RunInputs {
    /// The records, sorted by id; candidate `i` is `records[i]`.
    pub records: Vec<RunRecord>,
    /// Their first latents, row-major.
    pub latents: Vec<f32>,
    /// The latent size.
    pub dim: usize,
    /// Their first actions as the selection's targets, row-major.
    pub predictions: Vec<f32>,
    /// The training latents.
    pub train_file: ArrayFile,
    /// The training actions, row-major.
    pub train_actions: Vec<f32>,
    /// Their size.
    pub action_dim: usize,
    /// The runs folder, as given.
    pub runs_name: String,
    /// The training latents' file.
    pub latents_path: PathBuf,
    /// The training actions' file.
    pub actions_path: PathBuf,
}

impl RunInputs {
    /// Read the records of `runs` and the training set in `train`.
    pub fn load(runs: &Path, train: &Path) -> Result<RunInputs, SelectionError> {
        let records = read_nonempty_run_folder(runs)?;
        let Some(first) = records.first() else {
            return Err(RunFolderError::Empty {
                path: runs.display().to_string(),
            }
            .into());
        };
        if let Some(other) = records
            .iter()
            .find(|r| r.policy != first.policy || r.policy_version != first.policy_version)
        {
            return Err(SelectionError::MixedPolicies {
                dir: runs.to_path_buf(),
                first: format!("`{}` version {}", first.policy, first.policy_version),
                first_id: first.id.clone(),
                other: format!("`{}` version {}", other.policy, other.policy_version),
                other_id: other.id.clone(),
            });
        }
        let mut latents = Vec::new();
        let mut predictions = Vec::new();
        let mut dim = None;
        for r in &records {
            let (Some(latent), Some(action)) = (&r.first_latent, &r.first_action) else {
                return Err(SelectionError::NoLatent { id: r.id.clone() });
            };
            let expected = *dim.get_or_insert(latent.len());
            if expected != latent.len() {
                return Err(SelectionError::LatentSize {
                    id: r.id.clone(),
                    found: latent.len(),
                    expected,
                });
            }
            latents.extend_from_slice(latent);
            predictions.extend_from_slice(&target(action));
        }
        let training = if train == Path::new(BUILTIN_TRAINING_SET) {
            TrainingArrays::builtin(&first.policy_version)?
        } else {
            TrainingArrays::read(train)?
        };
        let TrainingArrays {
            meta,
            latents: train_file,
            actions: train_actions_file,
            latents_path,
            actions_path,
        } = training;
        if let Some(r) = records
            .iter()
            .find(|r| r.policy_version != meta.policy_version)
        {
            return Err(SelectionError::VersionMismatch {
                id: r.id.clone(),
                found: r.policy_version.clone(),
                dataset: train.to_path_buf(),
                expected: meta.policy_version.clone(),
            });
        }
        let (train_actions, action_dim) = train_actions_file.vectors()?;
        let rows = train_file.shape().first().copied().unwrap_or(0);
        if rows != meta.samples || train_actions.len() != meta.samples * action_dim {
            return Err(SelectionError::BadDataset {
                path: train.to_path_buf(),
                problem: format!(
                    "incomplete: meta.json says {} samples, the arrays disagree",
                    meta.samples
                ),
            });
        }
        Ok(RunInputs {
            records,
            latents,
            dim: dim.unwrap_or(0),
            predictions,
            train_file,
            train_actions,
            action_dim,
            runs_name: runs.display().to_string(),
            latents_path,
            actions_path,
        })
    }

    /// The training samples and the candidates, as [`select::select`] takes them.
    pub fn samples(&self) -> Result<(select::Samples<'_>, select::Samples<'_>), SelectError> {
        let actions_name = self.actions_path.to_str().unwrap_or("actions.npy");
        let train = select::Samples {
            features: self.train_file.features()?,
            actions: Actions::vectors(actions_name, &self.train_actions, self.action_dim)?,
        };
        Ok((train, self.candidates_of(&self.latents, &self.predictions)?))
    }

    /// The latents and predicted actions of the candidates `rows` (indices into
    /// `records`), row-major: a sub-pool, such as one task's cases.
    pub fn rows(&self, rows: &[usize]) -> (Vec<f32>, Vec<f32>) {
        let per = self.predictions.len() / self.records.len().max(1);
        let mut latents = Vec::with_capacity(rows.len() * self.dim);
        let mut predictions = Vec::with_capacity(rows.len() * per);
        for &i in rows {
            latents.extend_from_slice(&self.latents[i * self.dim..(i + 1) * self.dim]);
            predictions.extend_from_slice(&self.predictions[i * per..(i + 1) * per]);
        }
        (latents, predictions)
    }

    /// Candidates made of `latents` and `predictions` in this folder's layout (all of
    /// them, or those of [`RunInputs::rows`]).
    pub fn candidates_of<'a>(
        &'a self,
        latents: &'a [f32],
        predictions: &'a [f32],
    ) -> Result<select::Samples<'a>, SelectError> {
        let per = self.predictions.len() / self.records.len().max(1);
        Ok(select::Samples {
            features: FeatureMatrix::new(&self.runs_name, self.dim, FeatureData::F32(latents))?,
            actions: Actions::vectors(&self.runs_name, predictions, per)?,
        })
    }
}

/// Mean and (population) standard deviation over repeats.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Stat {
    /// The mean.
    pub mean: f64,
    /// The standard deviation.
    pub std: f64,
}

impl Stat {
    /// The statistics of `values` (0 ± 0 for none).
    pub fn of(values: &[f64]) -> Stat {
        let n = values.len().max(1) as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        Stat {
            mean,
            std: var.sqrt(),
        }
    }
}

/// One strategy's figures over the repeats.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct StrategyScore {
    /// The strategy.
    pub strategy: Strategy,
    /// Share of the selected tests that failed.
    pub failure_rate: Stat,
    /// Share of the pool's trajectory-coverage cells the selected tests reach.
    pub coverage: Stat,
    /// Distinct (task, failure kind) pairs among the selected tests.
    pub failure_kinds: Stat,
}

/// Every strategy at one budget, scored by the pool's outcomes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Evaluation {
    /// Candidates.
    pub pool: usize,
    /// The pool's own failure rate (what random selection expects).
    pub pool_failure_rate: f64,
    /// Tests each strategy selected.
    pub budget: usize,
    /// Repeats (seeds 0..repeats).
    pub repeats: u32,
    /// The coverage cells' version.
    pub coverage_version: u32,
    /// One row per strategy, in the order asked.
    pub strategies: Vec<StrategyScore>,
    /// How well the scores selection ranks by tell the pool's failures from its successes
    /// (`None` when the pool holds only one of the two).
    pub failure_prediction: Option<FailurePrediction>,
}

/// Areas under the ROC curve of the candidates' scores for predicting failure: 0.5 is
/// chance, 1 a score above which every case fails and below which none does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FailurePrediction {
    /// Of the mean cosine distance to the K_T nearest training latents.
    pub distance_auroc: f64,
    /// Of the uncertainty U.
    pub uncertainty_auroc: f64,
}

/// The area under the ROC curve of `scores` for telling `positive` cases from the others
/// (the probability that a random positive scores above a random negative, ties counting
/// half); `None` without both kinds of case.
pub fn auroc(scores: &[f64], positive: &[bool]) -> Option<f64> {
    let mut ranked: Vec<(f64, bool)> = scores
        .iter()
        .copied()
        .zip(positive.iter().copied())
        .collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
    let positives = ranked.iter().filter(|r| r.1).count();
    let negatives = ranked.len() - positives;
    if positives == 0 || negatives == 0 {
        return None;
    }
    // Mann–Whitney: the positives' rank sum, tied scores sharing their mean rank.
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < ranked.len() {
        let mut j = i;
        while j < ranked.len() && ranked[j].0 == ranked[i].0 {
            j += 1;
        }
        let mean_rank = (i + j + 1) as f64 / 2.0;
        rank_sum += mean_rank * ranked[i..j].iter().filter(|r| r.1).count() as f64;
        i = j;
    }
    let p = positives as f64;
    Some((rank_sum - p * (p + 1.0) / 2.0) / (p * negatives as f64))
}

/// What [`evaluate`] compares.
#[derive(Debug, Clone)]
pub struct EvaluationRequest {
    /// The strategies.
    pub strategies: Vec<Strategy>,
    /// Tests per strategy.
    pub budget: Budget,
    /// Repeats per strategy (seeds 0..repeats; only `random` differs between them).
    pub repeats: u32,
    /// The selection's hyper-parameters.
    pub params: Params,
    /// Worker threads (`None`: every core).
    pub threads: Option<NonZeroUsize>,
}

/// Score every strategy of `request` on `inputs`: which of its picks failed, how much of the
/// pool's trajectory coverage they reach, how many distinct failures they show.
pub fn evaluate(
    inputs: &RunInputs,
    request: &EvaluationRequest,
) -> Result<Evaluation, SelectionError> {
    let (train, candidates) = inputs.samples()?;
    let records = &inputs.records;
    if let Some(r) = records
        .iter()
        .find(|r| r.steps > 0 && r.tcp_path.is_empty())
    {
        return Err(SelectionError::NoTcpPath { id: r.id.clone() });
    }
    let cells: Vec<_> = records.iter().map(coverage_cells).collect();
    let all_cells: BTreeSet<_> = cells.iter().flatten().copied().collect();
    let pool_failures = records.iter().filter(|r| !r.success_final).count();
    let mut rows = Vec::new();
    let mut budget = 0;
    for &strategy in &request.strategies {
        let (mut rates, mut covers, mut kinds) = (Vec::new(), Vec::new(), Vec::new());
        for seed in 0..u64::from(request.repeats) {
            let selection = select::select(
                &train,
                &candidates,
                &Request {
                    strategy,
                    budget: request.budget,
                    params: request.params,
                    seed,
                    threads: request.threads,
                },
            )?;
            budget = selection.budget;
            let picked: Vec<usize> = selection.picks.iter().map(|p| p.index).collect();
            let failed = picked
                .iter()
                .filter(|&&i| !records[i].success_final)
                .count();
            rates.push(failed as f64 / picked.len().max(1) as f64);
            let covered: BTreeSet<_> = picked
                .iter()
                .flat_map(|&i| cells[i].iter().copied())
                .collect();
            covers.push(covered.len() as f64 / all_cells.len().max(1) as f64);
            let distinct: BTreeSet<_> = picked
                .iter()
                .filter_map(|&i| {
                    let r = &records[i];
                    r.failure.as_ref().map(|f| (r.task, f.clone()))
                })
                .collect();
            kinds.push(distinct.len() as f64);
        }
        rows.push(StrategyScore {
            strategy,
            failure_rate: Stat::of(&rates),
            coverage: Stat::of(&covers),
            failure_kinds: Stat::of(&kinds),
        });
    }
    let scores = select::candidate_scores(&train, &candidates, &request.params, request.threads)?;
    let failed: Vec<bool> = records.iter().map(|r| !r.success_final).collect();
    let failure_prediction = auroc(&scores.distance, &failed)
        .zip(auroc(&scores.uncertainty, &failed))
        .map(|(distance_auroc, uncertainty_auroc)| FailurePrediction {
            distance_auroc,
            uncertainty_auroc,
        });
    Ok(Evaluation {
        failure_prediction,
        pool: records.len(),
        pool_failure_rate: pool_failures as f64 / records.len().max(1) as f64,
        budget,
        repeats: request.repeats,
        coverage_version: COVERAGE_VERSION,
        strategies: rows,
    })
}

#[cfg(test)]
mod tests {
    use super::auroc;

    #[test]
    fn auroc_counts_ordered_pairs_and_ties_as_half() {
        let failed = [true, true, false, false];
        assert_eq!(auroc(&[0.9, 0.8, 0.2, 0.1], &failed), Some(1.0));
        assert_eq!(auroc(&[0.1, 0.2, 0.8, 0.9], &failed), Some(0.0));
        assert_eq!(auroc(&[0.5; 4], &failed), Some(0.5));
        // One positive above both negatives, the other between them: 3 of 4 pairs.
        assert_eq!(auroc(&[0.9, 0.3, 0.5, 0.1], &failed), Some(0.75));
        // A tie between a positive and a negative counts half: (1 + 1 + 0.5 + 1) / 4.
        assert_eq!(auroc(&[0.9, 0.5, 0.5, 0.1], &failed), Some(0.875));
        assert_eq!(auroc(&[0.1, 0.2], &[true, true]), None);
        assert_eq!(auroc(&[], &[]), None);
    }
}
