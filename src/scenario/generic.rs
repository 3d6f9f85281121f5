//! The generic bodies a system's [`SystemScenario`] implementation calls
//! with its [`LearningProblem`]: labels, draws, features and learned rows of
//! states given as rows of numbers.

use super::*;
use crate::core::plant::Label;
use crate::core::viability::WitnessSearch;
use crate::learn::problem::viability_all;

/// Parses `values` (row-major, one sample per row) into samples of `problem`
/// and labels them with `surfaces`.
pub fn label_values<L, const N: usize, const M: usize>(
    problem: &L,
    values: &[f64],
    surfaces: &[Hypersurface],
    horizon: Option<usize>,
) -> Result<Vec<i8>, AppError>
where
    L: LearningProblem<N, M>,
{
    // A user's own states: labelled every time (the label cache serves the
    // repeated draws of training, and would make a timing loop measure it).
    labels_of(problem, values, |samples| {
        label_all_uncached(problem, samples, surfaces, horizon)
    })
}

/// Parses `values` as [`label_values`] does and labels them with the
/// viability oracle ([`crate::core::viability`]) at `horizon`.
pub fn viability_values<L, const N: usize, const M: usize>(
    problem: &L,
    values: &[f64],
    horizon: Option<usize>,
    search: &WitnessSearch,
) -> Result<Vec<i8>, AppError>
where
    L: LearningProblem<N, M>,
{
    labels_of(problem, values, |samples| {
        viability_all(problem, samples, horizon, search)
    })
}

/// The labels `label` gives the samples of `values`; on an error, the
/// first state that fails alone is named (found on the error path only).
fn labels_of<L, const N: usize, const M: usize>(
    problem: &L,
    values: &[f64],
    label: impl Fn(&[L::Sample]) -> Result<Vec<Label>, ControlError>,
) -> Result<Vec<i8>, AppError>
where
    L: LearningProblem<N, M>,
{
    let names = problem.sample_names();
    let k = names.len();
    check_states(&names, values)?;
    let samples: Vec<L::Sample> = values
        .chunks(k)
        .filter_map(|c| problem.sample_from(c))
        .collect();
    match label(&samples) {
        Ok(labels) => Ok(labels.into_iter().map(|l| l.as_i8()).collect()),
        Err(e) => {
            let bad = (0..samples.len()).find(|&i| label(&samples[i..=i]).is_err());
            Err(match bad {
                Some(i) => AppError::Input(format!(
                    "state {i} ({}): {e}",
                    names
                        .iter()
                        .zip(&values[i * k..(i + 1) * k])
                        .map(|(n, v)| format!("{n} = {v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )),
                None => e.into(),
            })
        }
    }
}

/// `n` states of `region` from `seed`, row-major in the columns of
/// [`LearningProblem::sample_names`] (the states training draws).
pub fn sample_values<L, const N: usize, const M: usize>(
    problem: &L,
    n: usize,
    region: Region,
    seed: u64,
) -> Vec<f64>
where
    L: LearningProblem<N, M>,
{
    sample_many(problem, n, region, seed)
        .iter()
        .flat_map(|s| problem.sample_values(s))
        .collect()
}

/// Features `z` (n × D) of the samples in `values` (n × k).
pub fn features_of<L, const N: usize, const M: usize>(problem: &L, values: &[f64]) -> Vec<f64>
where
    L: LearningProblem<N, M>,
{
    let k = problem.sample_names().len();
    let d = problem.features().dim();
    let mut out = Vec::with_capacity(values.len() / k.max(1) * d);
    let mut z = [0.0; MAX_FEATURES];
    for chunk in values.chunks_exact(k.max(1)) {
        if let Some(sample) = problem.sample_from(chunk) {
            sample_features(problem, &sample, &mut z[..d]);
            out.extend_from_slice(&z[..d]);
        }
    }
    out
}

/// The learned rows of `surfaces` at each sample of `values` (its first obstacle).
pub fn rows_of<L, const N: usize, const M: usize>(
    problem: &L,
    values: &[f64],
    surfaces: &[Hypersurface],
) -> Result<LearnedRows, AppError>
where
    L: LearningProblem<N, M>,
{
    let k = problem.sample_names().len();
    let mut a = Vec::new();
    let mut c = Vec::new();
    for chunk in values.chunks_exact(k.max(1)) {
        let sample = problem
            .sample_from(chunk)
            .ok_or_else(|| AppError::Input(format!("a state needs {k} numbers")))?;
        let s = problem.situation(&sample);
        let o = s
            .obstacles
            .first()
            .ok_or_else(|| AppError::Input("the scenario places no obstacle".into()))?;
        for h in surfaces {
            let (row, _) = problem
                .plant()
                .learned_row(problem.features(), h, &s.x, s.t, o)
                .map_err(|e: RowError| AppError::Control(e.into()))?;
            a.extend_from_slice(&row.a);
            c.push(row.c);
        }
    }
    Ok((a, c, M))
}
