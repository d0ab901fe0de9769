//! The movable objects of the tabletop: their sizes, mask labels and current poses.

/// A movable object of the paper's tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectKind {
    /// The black jello box pushed in tasks 1 to 4.
    BlackBox,
    /// The red jello box standing in the way in tasks 2 and 4.
    RedBox,
    /// The yellow towel of task 5.
    Towel,
    /// The green pea riding on the towel in task 5.
    Pea,
}

/// How an object is shaped: a box footprint or a disc, extruded to its height above the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Footprint {
    Rect { half_x_m: f32, half_y_m: f32 },
    Disc { radius_m: f32 },
}

impl Footprint {
    /// Whether a point of the object's own frame lies inside.
    pub fn contains(self, local_m: [f32; 2]) -> bool {
        let [x, y] = local_m;
        match self {
            Footprint::Rect { half_x_m, half_y_m } => x.abs() <= half_x_m && y.abs() <= half_y_m,
            Footprint::Disc { radius_m } => x.hypot(y) <= radius_m,
        }
    }
}

impl ObjectKind {
    /// Its value in the ground-truth label image (0 is background; stable across tasks).
    pub fn label(self) -> u8 {
        match self {
            ObjectKind::BlackBox => 1,
            ObjectKind::RedBox => 2,
            ObjectKind::Towel => 3,
            ObjectKind::Pea => 4,
        }
    }

    /// Its footprint in its own frame; boxes are 9 x 6 cm like the paper's jello boxes.
    pub fn footprint(self) -> Footprint {
        match self {
            ObjectKind::BlackBox | ObjectKind::RedBox => Footprint::Rect {
                half_x_m: 0.045,
                half_y_m: 0.03,
            },
            ObjectKind::Towel => Footprint::Rect {
                half_x_m: 0.08,
                half_y_m: 0.06,
            },
            ObjectKind::Pea => Footprint::Disc { radius_m: 0.008 },
        }
    }

    /// Height of its top above the surface it rests on; the tool touches it only below this.
    pub fn height_m(self) -> f32 {
        match self {
            ObjectKind::BlackBox | ObjectKind::RedBox => 0.035,
            ObjectKind::Towel => 0.004,
            ObjectKind::Pea => 0.016,
        }
    }

    /// Mass, so pushing the heavier red box takes more than the black one.
    pub fn mass_kg(self) -> f32 {
        match self {
            ObjectKind::BlackBox => 0.1,
            ObjectKind::RedBox => 0.3,
            ObjectKind::Towel => 0.03,
            ObjectKind::Pea => 0.001,
        }
    }

    /// Coulomb friction coefficient against the table top.
    pub fn table_friction(self) -> f32 {
        match self {
            ObjectKind::BlackBox | ObjectKind::RedBox => 0.4,
            ObjectKind::Towel => 0.6,
            ObjectKind::Pea => 0.3,
        }
    }
}

/// Where an object is now, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectState {
    pub kind: ObjectKind,
    pub x_m: f32,
    pub y_m: f32,
    /// Rotation about the table normal (base z).
    pub yaw_rad: f32,
    /// Height of its underside: 0 on the table, the towel's thickness for the pea on the towel.
    pub base_z_m: f32,
    /// False once it has been pushed over an edge and fallen; it is then neither drawn nor simulated.
    pub on_table: bool,
}

impl ObjectState {
    pub fn xy_m(&self) -> [f32; 2] {
        [self.x_m, self.y_m]
    }

    /// Whether the base-frame point `xy_m` lies over its footprint.
    pub fn covers(&self, xy_m: [f32; 2]) -> bool {
        let (s, c) = self.yaw_rad.sin_cos();
        let (dx, dy) = (xy_m[0] - self.x_m, xy_m[1] - self.y_m);
        self.kind
            .footprint()
            .contains([c * dx + s * dy, -s * dx + c * dy])
    }
}
