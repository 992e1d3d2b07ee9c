//! The person in the cell, for perception: skeletons from any source (the scenario's
//! capture played at the simulator's time, or lines from a tracker), the imitation targets
//! of the arms whose task is to imitate (`human::imitation`, one [`Imitator`] per arm), and
//! the person's limbs as capsule obstacles. Pure: skeletons and times in, messages out.

use human::imitation::Observed;
use human::limbs::{LimbParams, limb_obstacles};
use human::{BvhPlayer, ImitationParams, Imitator};
use protocol::{ObstacleMsg, Skeleton, TargetKind, TaskTargetMsg};

use protocol::ns_of_s;

/// The person, the imitating arms and the limbs.
#[derive(Debug, Clone)]
pub struct HumanCell {
    player: Option<BvhPlayer>,
    imitators: Vec<Option<Imitator>>,
    limbs: Option<LimbParams>,
    newest: Option<(Skeleton, f64)>,
    previous: Option<(Skeleton, f64)>,
    dropped: u64,
    /// The person the arms follow and when they were last seen: the first person seen,
    /// until they are gone for `max_age_s` (then whoever is seen next).
    following: Option<(u32, f64)>,
    max_age_s: f64,
}

impl HumanCell {
    /// The person of a scenario's set-up: its capture (when it has a `[human]` section), an
    /// imitator for every arm whose task is `imitate`, starting at the arm's configuration.
    /// `None` when the scenario has neither.
    pub fn of(setup: &scenario::Setup) -> Option<Self> {
        let params = setup.human.as_ref().map_or_else(ImitationParams::default, |h| h.imitation);
        let imitators: Vec<Option<Imitator>> = setup
            .tasks
            .iter()
            .zip(&setup.world.arms)
            .map(|(t, arm)| t.imitation().map(|m| Imitator::new(m, params, arm.state.q.as_slice())))
            .collect();
        if setup.human.is_none() && imitators.iter().all(Option::is_none) {
            return None;
        }
        Some(Self {
            player: setup.human.as_ref().map(|h| h.player.clone()),
            imitators,
            // The capture's limbs are world obstacles on sampled paths (`scenario::build`),
            // reported with the others; a live person's come from here (`set_limbs`).
            limbs: None,
            newest: None,
            previous: None,
            dropped: 0,
            following: None,
            max_age_s: params.max_age_s,
        })
    }

    /// A person without capture, imitating arms or limbs (skeletons are only passed on).
    pub fn bare() -> Self {
        Self {
            player: None,
            imitators: Vec::new(),
            limbs: None,
            newest: None,
            previous: None,
            dropped: 0,
            following: None,
            max_age_s: ImitationParams::default().max_age_s,
        }
    }

    /// Publish the limbs of the skeletons observed as obstacles (a live person), or not.
    pub fn set_limbs(&mut self, limbs: Option<LimbParams>) {
        self.limbs = limbs;
    }

    /// Replace the capture (`--source bvh FILE`), or drop it (`None`: skeletons come from
    /// [`HumanCell::observe`] only).
    pub fn set_player(&mut self, player: Option<BvhPlayer>) {
        self.player = player;
    }

    /// Play the capture at cell time `t_s` and observe its skeleton; the skeleton, if the
    /// capture has one then.
    pub fn play(&mut self, t_s: f64) -> Option<&Skeleton> {
        let sk = self.player.as_mut()?.skeleton(t_s, ns_of_s(t_s))?;
        self.observe(sk, t_s);
        self.newest.as_ref().map(|(s, _)| s)
    }

    /// A skeleton from any source, seen at cell time `t_s`. The imitating arms follow one
    /// person: the first seen, until they are gone for `max_age_s`.
    pub fn observe(&mut self, sk: Skeleton, t_s: f64) {
        let other = self.following.is_some_and(|(p, seen)| p != sk.person_id && t_s - seen <= self.max_age_s);
        if !other {
            self.following = Some((sk.person_id, t_s));
            for im in self.imitators.iter_mut().flatten() {
                if let Observed::Dropped(_) = im.observe(&sk, t_s) {
                    self.dropped += 1;
                }
            }
        }
        self.previous = self.newest.take();
        self.newest = Some((sk, t_s));
    }

    /// The newest skeleton.
    pub fn newest(&self) -> Option<&Skeleton> {
        self.newest.as_ref().map(|(s, _)| s)
    }

    /// Arm-skeletons not usable for imitation (an arm joint unseen or below the confidence
    /// threshold), counted once per imitating arm.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Whether arm `arm` imitates.
    pub fn imitates(&self, arm: usize) -> bool {
        self.imitators.get(arm).is_some_and(Option::is_some)
    }

    /// The target of imitating arm `arm` at `t_s` (`TargetKind::None` while no fresh skeleton
    /// is held); `None` when the arm does not imitate.
    pub fn target(&mut self, arm: usize, t_s: f64) -> Option<TaskTargetMsg> {
        let im = self.imitators.get_mut(arm)?.as_mut()?;
        let kind = match im.target(t_s) {
            Some((q, qd)) => TargetKind::Joint { q_rad: q.to_vec(), qd_rad_s: qd.to_vec() },
            None => TargetKind::None,
        };
        Some(TaskTargetMsg::new(ns_of_s(t_s), kind))
    }

    /// The limbs of the newest skeleton as obstacles (when the scenario asks for them).
    pub fn limbs(&self, out: &mut Vec<ObstacleMsg>) {
        let (Some(p), Some((sk, t))) = (&self.limbs, &self.newest) else { return };
        let previous = self.previous.as_ref().map(|(s, t0)| (s, t - t0));
        limb_obstacles(sk, p, previous, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arms_follow_one_person_until_they_are_gone() {
        let s = scenario::catalog::load("dual-lwr-imitation").unwrap();
        let setup = scenario::build(&s).unwrap();
        let mut cell = HumanCell::of(&setup).unwrap();
        cell.set_player(None);
        let mut player = setup.human.as_ref().unwrap().player.clone();
        let person = |id: u32, t: f64, player: &mut BvhPlayer| {
            let mut sk = player.skeleton(t, ns_of_s(t)).unwrap();
            sk.person_id = id;
            sk
        };
        cell.observe(person(5, 0.0, &mut player), 0.0);
        assert_eq!(cell.following.map(|f| f.0), Some(5));
        // Someone else in view while person 5 is: published, not followed.
        cell.observe(person(7, 0.1, &mut player), 0.1);
        assert_eq!(cell.following, Some((5, 0.0)));
        assert_eq!(cell.newest().map(|s| s.person_id), Some(7), "still the newest skeleton");
        // Person 5 gone for longer than max_age_s: person 7 is followed.
        cell.observe(person(7, 1.0, &mut player), 1.0);
        assert_eq!(cell.following, Some((7, 1.0)));
        assert!(matches!(cell.target(0, 1.0).map(|t| t.target), Some(TargetKind::Joint { .. })));
    }
}
