//! The four discrete actions of the point-goal task, numbered as in habitat (and as the DD-PPO
//! logits), and their step sizes: one type shared by the controller, the policy, the bridge and the
//! simulator.

use serde::{Deserialize, Serialize};

use crate::CoreError;

/// One discrete action; the discriminants are habitat's action indices (and DD-PPO's logits order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiscreteAction {
    /// End the episode where the robot stands.
    Stop = 0,
    /// Drive straight ahead by [`ActionSteps::forward_m`].
    MoveForward = 1,
    /// Rotate in place counter-clockwise by [`ActionSteps::turn_deg`].
    TurnLeft = 2,
    /// Rotate in place clockwise by [`ActionSteps::turn_deg`].
    TurnRight = 3,
}

impl DiscreteAction {
    /// All actions in index order.
    pub const ALL: [DiscreteAction; 4] = [
        DiscreteAction::Stop,
        DiscreteAction::MoveForward,
        DiscreteAction::TurnLeft,
        DiscreteAction::TurnRight,
    ];

    /// The habitat action index.
    pub fn index(self) -> u8 {
        self as u8
    }

    /// The action of a habitat index; an index outside 0..=3 is an error.
    pub fn from_index(index: i64) -> Result<Self, CoreError> {
        match index {
            0 => Ok(Self::Stop),
            1 => Ok(Self::MoveForward),
            2 => Ok(Self::TurnLeft),
            3 => Ok(Self::TurnRight),
            other => Err(CoreError::InvalidActionIndex(other)),
        }
    }

    /// The nominal motion of this action in the robot's base frame: (forward metres, left-turn radians).
    pub fn nominal_motion(self, steps: &ActionSteps) -> (f64, f64) {
        match self {
            Self::Stop => (0.0, 0.0),
            Self::MoveForward => (steps.forward_m, 0.0),
            Self::TurnLeft => (0.0, steps.turn_rad()),
            Self::TurnRight => (0.0, -steps.turn_rad()),
        }
    }
}

impl std::fmt::Display for DiscreteAction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Stop => "stop",
            Self::MoveForward => "move_forward",
            Self::TurnLeft => "turn_left",
            Self::TurnRight => "turn_right",
        })
    }
}

/// How far one forward step goes and how far one turn rotates. The controller, the bridge and the
/// simulator must share one value of this (the robot turns 15 deg; the public DD-PPO checkpoints
/// were trained with 10 deg).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActionSteps {
    /// Length of one `move_forward`, metres.
    pub forward_m: f64,
    /// Angle of one `turn_left` / `turn_right`, degrees.
    pub turn_deg: f64,
}

impl Default for ActionSteps {
    fn default() -> Self {
        Self { forward_m: 0.25, turn_deg: 15.0 }
    }
}

impl ActionSteps {
    /// The turn angle in radians.
    pub fn turn_rad(&self) -> f64 {
        self.turn_deg.to_radians()
    }

    /// Checks that both steps are positive and finite.
    pub fn validate(&self) -> Result<(), CoreError> {
        if !(self.forward_m.is_finite() && self.forward_m > 0.0) {
            return Err(CoreError::InvalidSteps(format!(
                "steps.forward_m must be positive, got {}",
                self.forward_m
            )));
        }
        if !(self.turn_deg.is_finite() && self.turn_deg > 0.0 && self.turn_deg < 180.0) {
            return Err(CoreError::InvalidSteps(format!(
                "steps.turn_deg must be in (0, 180), got {}",
                self.turn_deg
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_follow_habitat_and_round_trip() {
        assert_eq!(DiscreteAction::Stop.index(), 0);
        assert_eq!(DiscreteAction::MoveForward.index(), 1);
        assert_eq!(DiscreteAction::TurnLeft.index(), 2);
        assert_eq!(DiscreteAction::TurnRight.index(), 3);
        for a in DiscreteAction::ALL {
            assert_eq!(DiscreteAction::from_index(i64::from(a.index())).unwrap(), a);
        }
        assert!(matches!(DiscreteAction::from_index(4), Err(CoreError::InvalidActionIndex(4))));
        assert!(DiscreteAction::from_index(-1).is_err());
    }

    #[test]
    fn nominal_motion_uses_steps_and_left_is_positive() {
        let steps = ActionSteps { forward_m: 0.3, turn_deg: 10.0 };
        assert_eq!(DiscreteAction::MoveForward.nominal_motion(&steps), (0.3, 0.0));
        let (_, left) = DiscreteAction::TurnLeft.nominal_motion(&steps);
        let (_, right) = DiscreteAction::TurnRight.nominal_motion(&steps);
        assert!((left - 10f64.to_radians()).abs() < 1e-12);
        assert!((right + 10f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn steps_validate_and_parse_with_defaults() {
        let parsed: ActionSteps = serde_json::from_str(r#"{"turn_deg": 10}"#).unwrap();
        assert_eq!(parsed, ActionSteps { forward_m: 0.25, turn_deg: 10.0 });
        assert!(serde_json::from_str::<ActionSteps>(r#"{"turn_degrees": 10}"#).is_err());
        assert!(ActionSteps { forward_m: 0.0, turn_deg: 15.0 }.validate().is_err());
        assert!(ActionSteps { forward_m: 0.25, turn_deg: f64::NAN }.validate().is_err());
        assert!(ActionSteps::default().validate().is_ok());
        let json = serde_json::to_string(&DiscreteAction::TurnLeft).unwrap();
        assert_eq!(json, "\"turn_left\"");
    }
}
