//! The uncertainty U of a candidate from its nearest training samples.
//!
//! With the candidate's K_T neighbours at cosine distances d_j and weights
//! w_j = exp(−d_j/τ):
//!
//! - **discrete**: p_c = Σ_j w_j·[a_j = c] / Σ_j w_j; ĉ is the policy's
//!   predicted class, c' the most probable other class, and U = p_c' / p_ĉ.
//!   When no neighbour shares the predicted class p_ĉ is 0; we divide by
//!   max(p_ĉ, ε) so U stays finite and such candidates still rank among
//!   themselves by p_c'.
//! - **continuous**: S = Σ_j w_j·exp(−‖â − a_j‖²/γ) / Σ_j w_j and
//!   U = −ln(S + ε).
//!
//! Both are ratios of weighted sums, so the weights are computed as
//! exp(−(d_j − d_min)/τ): the common factor exp(−d_min/τ) cancels and a small
//! τ cannot underflow every weight to zero.

use super::actions::{ActionValues, Actions};
use super::knn::Neighbors;
use super::params::Params;

/// Neighbour weights `exp(−(d − d_min)/τ)`, proportional to `exp(−d/τ)`.
pub fn weights(distances: &[f64], tau: f64) -> Vec<f64> {
    let min = distances.iter().copied().fold(f64::INFINITY, f64::min);
    distances
        .iter()
        .map(|&d| (-(d - min) / tau).exp())
        .collect()
}

/// Discrete U = p_c' / max(p_ĉ, ε) for one candidate with neighbour classes `classes`.
pub fn discrete(distances: &[f64], classes: &[i64], predicted: i64, tau: f64, epsilon: f64) -> f64 {
    let w = weights(distances, tau);
    let total: f64 = w.iter().sum();
    if total == 0.0 {
        return 0.0;
    }
    // Sum the weight of each class; K_T is small, so a sort beats a map.
    let mut votes: Vec<(i64, f64)> = classes.iter().copied().zip(w).collect();
    votes.sort_unstable_by_key(|v| v.0);
    let mut p_predicted = 0.0;
    let mut p_other: f64 = 0.0;
    let mut i = 0;
    while i < votes.len() {
        let class = votes[i].0;
        let mut mass = 0.0;
        while i < votes.len() && votes[i].0 == class {
            mass += votes[i].1;
            i += 1;
        }
        let p = mass / total;
        if class == predicted {
            p_predicted = p;
        } else {
            p_other = p_other.max(p);
        }
    }
    p_other / p_predicted.max(epsilon)
}

/// Continuous U = −ln(S + ε) for one candidate with predicted action `predicted`
/// and neighbour actions `actions`.
pub fn continuous<'a>(
    distances: &[f64],
    actions: impl IntoIterator<Item = &'a [f32]>,
    predicted: &[f32],
    tau: f64,
    gamma: f64,
    epsilon: f64,
) -> f64 {
    let w = weights(distances, tau);
    let total: f64 = w.iter().sum();
    let agreement: f64 = w
        .iter()
        .zip(actions)
        .map(|(&wj, aj)| {
            let sq: f64 = predicted
                .iter()
                .zip(aj)
                .map(|(&p, &a)| (f64::from(p) - f64::from(a)).powi(2))
                .sum();
            wj * (-sq / gamma).exp()
        })
        .sum();
    let s = if total > 0.0 { agreement / total } else { 0.0 };
    -(s + epsilon).ln()
}

/// U for every candidate, from its neighbours among the training samples.
///
/// The caller has checked that both action sets are of the same kind (and
/// width) and match their feature matrices row for row.
pub fn uncertainties(
    neighbors: &Neighbors,
    train: &Actions<'_>,
    predictions: &Actions<'_>,
    params: &Params,
) -> Vec<f64> {
    let mut distances = Vec::with_capacity(neighbors.k());
    (0..neighbors.rows())
        .map(|row| {
            distances.clear();
            distances.extend(neighbors.distances(row));
            let idx = neighbors.indices(row);
            match (train.values(), predictions.values()) {
                (ActionValues::Classes(classes), ActionValues::Classes(predicted)) => {
                    let neighbour_classes: Vec<i64> =
                        idx.iter().map(|&j| classes[j as usize]).collect();
                    discrete(
                        &distances,
                        &neighbour_classes,
                        predicted[row],
                        params.tau,
                        params.epsilon,
                    )
                }
                _ => {
                    let predicted = predictions.vector(row).unwrap_or(&[]);
                    let actions = idx.iter().map(|&j| train.vector(j as usize).unwrap_or(&[]));
                    continuous(
                        &distances,
                        actions,
                        predicted,
                        params.tau,
                        params.gamma,
                        params.epsilon,
                    )
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12 * (1.0 + b.abs())
    }

    #[test]
    fn weights_are_proportional_to_exp_minus_d_over_tau() {
        let w = weights(&[0.1, 0.3, 0.2], 0.1);
        // Relative to the nearest: e^0, e^-2, e^-1.
        assert!(close(w[0], 1.0));
        assert!(close(w[1], (-2.0f64).exp()));
        assert!(close(w[2], (-1.0f64).exp()));
        // A tiny τ does not underflow the nearest weight.
        assert!(close(weights(&[0.5, 0.9], 1e-6)[0], 1.0));
    }

    #[test]
    fn discrete_ratio_by_hand() {
        // τ = 1, distances 0, 0, ln 2: weights 1, 1, 1/2; total 2.5.
        // Classes 7, 3, 3: p_7 = 0.4, p_3 = 0.6.
        let d = [0.0, 0.0, 2f64.ln()];
        let u = discrete(&d, &[7, 3, 3], 7, 1.0, 1e-9);
        assert!(close(u, 0.6 / 0.4), "{u}");
        let u = discrete(&d, &[7, 3, 3], 3, 1.0, 1e-9);
        assert!(close(u, 0.4 / 0.6), "{u}");
        // Three classes: the best other class counts, not the sum of the others.
        let u = discrete(&[0.0; 4], &[1, 2, 2, 5], 1, 1.0, 1e-9);
        assert!(close(u, 0.5 / 0.25), "{u}");
        // Unanimous neighbours: no other class, no uncertainty.
        assert_eq!(discrete(&[0.1, 0.2], &[4, 4], 4, 0.1, 1e-9), 0.0);
        // The prediction disagrees with every neighbour: p_ĉ floored at ε.
        let u = discrete(&[0.0, 0.0], &[4, 4], 9, 0.1, 1e-3);
        assert!(close(u, 1.0 / 1e-3), "{u}");
    }

    #[test]
    fn continuous_log_by_hand() {
        // τ = 1, distances 0 and ln 3: weights 1 and 1/3 (total 4/3).
        // γ = 2, predicted (0, 0), actions (0, 0) and (2, 0): kernels 1 and e^-2.
        let d = [0.0, 3f64.ln()];
        let actions: [&[f32]; 2] = [&[0.0, 0.0], &[2.0, 0.0]];
        let u = continuous(&d, actions, &[0.0, 0.0], 1.0, 2.0, 1e-6);
        let s = (1.0 + (-2.0f64).exp() / 3.0) / (4.0 / 3.0);
        assert!(close(u, -(s + 1e-6).ln()), "{u}");
        // Perfect agreement: U = −ln(1 + ε) ≈ 0; total disagreement: U = −ln ε.
        let same: [&[f32]; 1] = [&[0.5]];
        assert!(close(
            continuous(&[0.2], same, &[0.5], 0.1, 1.0, 1e-6),
            -(1.0f64 + 1e-6).ln()
        ));
        let far: [&[f32]; 1] = [&[1e3]];
        assert!(close(
            continuous(&[0.2], far, &[0.0], 0.1, 1.0, 1e-6),
            -(1e-6f64).ln()
        ));
    }

    #[test]
    fn more_disagreement_means_more_uncertainty() {
        let d = [0.1, 0.2, 0.3];
        let near: [&[f32]; 3] = [&[0.0], &[0.1], &[0.0]];
        let far: [&[f32]; 3] = [&[1.0], &[0.9], &[1.2]];
        let u_near = continuous(&d, near, &[0.0], 0.1, 0.5, 1e-6);
        let u_far = continuous(&d, far, &[0.0], 0.1, 0.5, 1e-6);
        assert!(u_far > u_near);
    }
}
