//! Exact clearance of the robot at one configuration: every moving capsule against the fixed
//! environment and the request's obstacles, and the checked self pairs. Pairs are sorted by a cheap
//! lower bound (bounding spheres; face slabs for boxes), and exact distances are computed only
//! for pairs that may be within the influence distance or closer than the best so far.

use nalgebra::Isometry3;

use crate::JointVector;
use crate::geometry::{self, Capsule, WorldShape};
use crate::kinematics::forward;
use crate::model::RobotModel;
use crate::qp::limits::collision::Pair;

/// What a robot shape's closest pair is against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairOther {
    /// Another robot shape (a self-collision pair), by shape index.
    Shape(usize),
    /// A world shape: the model's environment first, then the request's obstacles.
    World(usize),
}

/// Robot-vs-world clearance at one configuration.
#[derive(Debug, Clone)]
pub struct Clearance {
    pub frames: Vec<Isometry3<f64>>,
    /// Exact minimum signed distance over every checked pair.
    pub min_distance_m: f64,
    /// The pair that set the minimum: a robot shape's index and what it is closest to.
    pub min_pair: Option<(usize, PairOther)>,
    /// Pairs closer than the influence distance, for the collision rows.
    pub close: Vec<Pair>,
}

/// The closest pair so far, and the pairs within the influence distance.
struct Nearest {
    best: f64,
    pair: Option<(usize, PairOther)>,
    close: Vec<Pair>,
}

/// A candidate pair: a lower bound on its distance, the robot shape and the other side.
type Candidate<'a> = (f64, usize, Other<'a>);

/// A candidate pair's other side, with its shape.
enum Other<'a> {
    Shape(usize, &'a Capsule),
    World(usize, &'a WorldShape),
}

impl<const N: usize> RobotModel<N> {
    /// World-frame collision capsules of every robot shape at `frames`.
    pub fn world_shapes(&self, frames: &[Isometry3<f64>]) -> Vec<Capsule> {
        self.shapes
            .iter()
            .map(|s| s.capsule.transformed(&frames[s.link]))
            .collect()
    }

    /// Exact clearance at q against the fixed environment plus `obstacles`.
    pub fn clearance(
        &self,
        q: &JointVector<N>,
        obstacles: &[WorldShape],
        influence_m: f64,
    ) -> Clearance {
        let frames = forward(self, q);
        let shapes = self.world_shapes(&frames);
        let spheres: Vec<_> = shapes.iter().map(Capsule::bounding_sphere).collect();
        let world: Vec<&WorldShape> = self.environment.iter().chain(obstacles).collect();
        let world_spheres: Vec<_> = world.iter().map(|b| b.bounding_sphere()).collect();

        // Candidate pairs with a cheap lower bound on their distance, in two lists: those that
        // may be within the influence distance (each checked exactly, nearest first) and the
        // rest (checked, nearest first, only while nothing within it was found: free space).
        // Sorting every pair was a quarter of a contact-rich correction's instructions, and the
        // face slabs of far pairs a tenth. Both sorts are stable: the order is a stable sort
        // of all pairs by the same bounds.
        let pairs = shapes.len() * world.len() + self.self_pairs.len();
        let mut near: Vec<Candidate> = Vec::with_capacity(pairs);
        let mut far: Vec<Candidate> = Vec::with_capacity(pairs);
        for (i, s) in self.shapes.iter().enumerate() {
            if s.link == 0 {
                continue; // the fixed base sits on its mount
            }
            for (w, b) in world.iter().enumerate() {
                // the slabs only where the spheres leave the pair near: a far pair needs its
                // tighter bound only in free space (below)
                let sphere = geometry::sphere_lower_bound(spheres[i], world_spheres[w]);
                let bound = if sphere < influence_m {
                    sphere.max(b.slab_lower_bound(&shapes[i]))
                } else {
                    sphere
                };
                let list = if bound < influence_m {
                    &mut near
                } else {
                    &mut far
                };
                list.push((bound, i, Other::World(w, b)));
            }
        }
        for &(i, j) in &self.self_pairs {
            let bound = geometry::sphere_lower_bound(spheres[i], spheres[j]);
            let list = if bound < influence_m {
                &mut near
            } else {
                &mut far
            };
            list.push((bound, i, Other::Shape(j, &shapes[j])));
        }
        near.sort_by(|a, b| a.0.total_cmp(&b.0));

        let mut found = Nearest {
            best: f64::INFINITY,
            pair: None,
            close: Vec::new(),
        };
        for (_, i, other) in &near {
            self.check(&shapes, *i, other, influence_m, &mut found);
        }
        // every far pair's bound is >= influence_m: none is needed once a near one is that close
        if found.best >= influence_m {
            for (bound, i, other) in &mut far {
                if let Other::World(_, b) = other {
                    *bound = bound.max(b.slab_lower_bound(&shapes[*i]));
                }
            }
            far.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (bound, i, other) in &far {
                if *bound >= found.best {
                    break; // sorted: no later pair can be closer
                }
                self.check(&shapes, *i, other, influence_m, &mut found);
            }
        }
        Clearance {
            frames,
            min_distance_m: found.best,
            min_pair: found.pair,
            close: found.close,
        }
    }

    /// One candidate pair's exact distance, folded into what was found so far.
    fn check(
        &self,
        shapes: &[Capsule],
        i: usize,
        other: &Other,
        influence_m: f64,
        found: &mut Nearest,
    ) {
        let prediction = influence_m.max(found.best.min(1e3));
        let (prox, link2, key) = match other {
            Other::World(w, b) => (
                b.proximity(&shapes[i], prediction),
                None,
                PairOther::World(*w),
            ),
            Other::Shape(j, c) => (
                geometry::capsule_capsule(&shapes[i], c, prediction),
                Some(self.shapes[*j].link),
                PairOther::Shape(*j),
            ),
        };
        let Some(prox) = prox else { return };
        if prox.distance_m < found.best {
            found.best = prox.distance_m;
            found.pair = Some((i, key));
        }
        if prox.distance_m < influence_m {
            found.close.push(Pair {
                link1: self.shapes[i].link,
                link2,
                proximity: prox,
            });
        }
    }

    /// Human-readable name of a clearance's closest pair, e.g. `eef|table`.
    pub fn pair_name(&self, pair: Option<(usize, PairOther)>, obstacles: &[WorldShape]) -> String {
        let Some((i, other)) = pair else {
            return String::new();
        };
        let link = |s: usize| self.link_names[self.shapes[s].link].clone();
        let other = match other {
            PairOther::Shape(j) => link(j),
            PairOther::World(w) => self
                .environment
                .iter()
                .chain(obstacles)
                .nth(w)
                .map(|b| b.id().to_owned())
                .unwrap_or_default(),
        };
        format!("{}|{}", link(i), other)
    }
}
