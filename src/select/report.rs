//! The document `vlamotor select --output FILE` writes: the picks, how they were chosen, from
//! which inputs, and how long each phase took.
//!
//! It lives in the library, not in the command line, because other commands read it back
//! (`repair --ids` takes its `selected` list) and `vlamotor schema --of selection` derives its
//! schema from these types.

use std::time::Duration;

use serde::Serialize;

use super::{Effective, RefineStrength, Selection, Stage, Strategy};

/// What `select` writes: the selected tests in selection order, and everything needed to
/// reproduce the choice.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct SelectionReport {
    /// The picks, in selection order.
    pub selected: Vec<SelectedTest>,
    /// The strategy that chose them.
    pub strategy: Strategy,
    /// β, resolved against the pool.
    pub budget: usize,
    /// Candidates in the pool.
    pub pool: usize,
    /// The parameters as given.
    pub params: ReportParams,
    /// The values the strategy derived from them for this budget.
    pub effective: Effective,
    /// The files the selection read.
    pub inputs: ReportInputs,
    /// Wall-clock time of each phase, in milliseconds.
    pub timings_ms: ReportTimings,
}

/// One selected test.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct SelectedTest {
    /// The case id (a run record's id), or the candidate's row when the candidates were a
    /// feature file.
    pub id: String,
    /// The candidate's row in the pool.
    pub index: usize,
    /// Its uncertainty U.
    pub uncertainty: f64,
    /// The distance-based score the strategy used, where it used one.
    pub redundancy: Option<f64>,
    /// Which step of the strategy chose it.
    pub stage: Stage,
}

/// How the actions were compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum ActionKind {
    /// Class labels (`p_c'/p_ĉ`).
    Discrete,
    /// Action vectors (a Gaussian kernel on their distance).
    Continuous,
}

/// The parameters of a selection, as given.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ReportParams {
    /// How the actions were compared.
    pub actions: ActionKind,
    /// The budget as given (`10`, `5%`).
    pub budget: String,
    /// τ, the distance scale of the neighbours' weights.
    pub tau: f64,
    /// K_T, training neighbours per candidate.
    pub k_train: usize,
    /// K_R, neighbours inside the set for redundancy.
    pub k_redundancy: usize,
    /// γ, the width of the continuous actions' kernel.
    pub gamma: f64,
    /// ε, added before the logarithm of continuous U.
    pub epsilon: f64,
    /// ρ, `auto` or a fixed fraction.
    pub refine_strength: RefineStrength,
    /// The random strategy's seed.
    pub seed: u64,
}

/// The files a selection read, as given.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ReportInputs {
    /// The training latents.
    pub train_features: String,
    /// The training actions.
    pub train_actions: String,
    /// The candidates' latents (a feature file, or the runs folder).
    pub candidates: String,
    /// The candidates' predicted actions (a file, or the runs folder).
    pub predictions: String,
}

/// Wall-clock time of each phase, in milliseconds (microsecond resolution).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ReportTimings {
    /// Reading the inputs.
    pub load: f64,
    /// Validating the feature matrices.
    pub check: f64,
    /// The nearest-neighbour search.
    pub knn: f64,
    /// U for every candidate.
    pub uncertainty: f64,
    /// The strategy itself.
    pub strategy: f64,
    /// Everything, from the start of loading.
    pub total: f64,
}

/// What a report says beyond the selection itself.
#[derive(Debug, Clone)]
pub struct ReportContext<'a> {
    /// How the actions were compared.
    pub actions: ActionKind,
    /// The budget as given.
    pub budget: String,
    /// The random strategy's seed.
    pub seed: u64,
    /// The files read.
    pub inputs: ReportInputs,
    /// The case ids, row for row with the candidates; without them a pick's id is its row.
    pub ids: Option<&'a [String]>,
    /// Time spent loading the inputs.
    pub load: Duration,
    /// Time spent in all, loading included.
    pub total: Duration,
}

impl SelectionReport {
    /// The report of `selection`.
    pub fn new(selection: &Selection, context: ReportContext<'_>) -> Self {
        let p = &selection.params;
        let t = &selection.timings;
        let id = |index: usize| {
            context
                .ids
                .and_then(|ids| ids.get(index))
                .cloned()
                .unwrap_or_else(|| index.to_string())
        };
        SelectionReport {
            selected: selection
                .picks
                .iter()
                .map(|pick| SelectedTest {
                    id: id(pick.index),
                    index: pick.index,
                    uncertainty: pick.uncertainty,
                    redundancy: pick.redundancy,
                    stage: pick.stage,
                })
                .collect(),
            strategy: selection.strategy,
            budget: selection.budget,
            pool: selection.pool,
            params: ReportParams {
                actions: context.actions,
                budget: context.budget,
                tau: p.tau,
                k_train: p.k_train,
                k_redundancy: p.k_redundancy,
                gamma: p.gamma,
                epsilon: p.epsilon,
                refine_strength: p.refine,
                seed: context.seed,
            },
            effective: selection.effective,
            inputs: context.inputs,
            timings_ms: ReportTimings {
                load: ms(context.load),
                check: ms(t.check),
                knn: ms(t.knn),
                uncertainty: ms(t.uncertainty),
                strategy: ms(t.strategy),
                total: ms(context.total),
            },
        }
    }
}

/// Milliseconds, rounded to the microsecond.
fn ms(d: Duration) -> f64 {
    (d.as_secs_f64() * 1e6).round() / 1e3
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::select::{Params, Pick};

    fn selection() -> Selection {
        Selection {
            picks: vec![
                Pick {
                    index: 2,
                    uncertainty: 1.5,
                    redundancy: Some(0.25),
                    stage: Stage::Ranked,
                },
                Pick {
                    index: 0,
                    uncertainty: 0.5,
                    redundancy: None,
                    stage: Stage::Fill,
                },
            ],
            strategy: Strategy::Vlamotor,
            budget: 2,
            pool: 3,
            params: Params::default(),
            effective: Effective::default(),
            timings: Default::default(),
        }
    }

    fn context(ids: Option<&[String]>) -> ReportContext<'_> {
        ReportContext {
            actions: ActionKind::Continuous,
            budget: "2".into(),
            seed: 7,
            inputs: ReportInputs {
                train_features: "z.npy".into(),
                train_actions: "a.npy".into(),
                candidates: "runs".into(),
                predictions: "runs".into(),
            },
            ids,
            load: Duration::from_micros(1500),
            total: Duration::from_millis(3),
        }
    }

    #[test]
    fn picks_are_named_by_their_case_id_or_else_their_row() {
        let ids: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let named = SelectionReport::new(&selection(), context(Some(&ids)));
        let names: Vec<&str> = named.selected.iter().map(|s| s.id.as_str()).collect();
        assert_eq!(names, ["c", "a"]);
        let rows = SelectionReport::new(&selection(), context(None));
        let names: Vec<&str> = rows.selected.iter().map(|s| s.id.as_str()).collect();
        assert_eq!(names, ["2", "0"]);
        assert_eq!(rows.timings_ms.load, 1.5);
        assert_eq!(rows.params.seed, 7);
    }

    #[test]
    fn the_json_has_the_fields_repair_reads() {
        let value =
            serde_json::to_value(SelectionReport::new(&selection(), context(None))).unwrap();
        assert_eq!(value["selected"][0]["id"], "2");
        assert_eq!(value["selected"][0]["stage"], "ranked");
        assert_eq!(value["params"]["actions"], "continuous");
        assert_eq!(value["params"]["refine_strength"], "auto");
        assert_eq!(value["strategy"], "vlamotor");
    }
}
