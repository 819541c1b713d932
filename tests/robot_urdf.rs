//! Loading URDFs other than the Panda, and the errors for bad ones.

use vlamotor::robot::{Ik, IkOptions, JointConfig, Robot, RobotError};

fn arm(extra_link: &str, tip_geometry: &str, joint2_limit: &str) -> String {
    format!(
        r#"<robot name="planar">
  <link name="base"/>
  <link name="upper"><collision><geometry><capsule radius="0.03" length="0.3"/></geometry></collision></link>
  <link name="fore"/>
  <link name="tool">{tip_geometry}</link>
  {extra_link}
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="10"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    {joint2_limit}
  </joint>
  <joint name="wrist" type="fixed">
    <parent link="fore"/><child link="tool"/><origin xyz="0.25 0 0"/>
  </joint>
</robot>"#
    )
}

const LIMIT: &str = r#"<limit lower="-2.5" upper="2.5" velocity="1" effort="10"/>"#;

#[test]
fn a_planar_arm_loads_and_solves() {
    let robot = Robot::from_urdf_str(&arm("", "", LIMIT), Some("tool")).unwrap();
    assert_eq!(robot.dof(), 2);
    assert_eq!(robot.joint_names(), vec!["shoulder", "elbow"]);
    assert!(robot.analytic().is_none());
    let q = JointConfig::from_row_slice(&[0.0, 0.0]);
    let tip = robot.fk(&q).translation.vector;
    assert!((tip.x - 0.55).abs() < 1e-12 && (tip.z - 0.1).abs() < 1e-12);
    // Default tip: the leaf with the most revolute joints above it.
    let default = Robot::from_urdf_str(&arm("", "", LIMIT), None).unwrap();
    assert_eq!(default.chain().tip_link, "tool");
    // A reachable planar pose solves numerically (position and the planar orientation).
    let target = robot.fk(&JointConfig::from_row_slice(&[0.4, -0.9]));
    let s = Ik::new(&robot)
        .solve(
            &target,
            &JointConfig::from_row_slice(&[0.0, 0.5]),
            &IkOptions::default(),
        )
        .unwrap();
    assert!(s.position_error < 1e-4);
    // URDF acceleration limits default when absent.
    assert_eq!(robot.limits()[0].acceleration, 10.0);
}

#[test]
fn errors_name_the_link_or_joint() {
    let unknown_tip = Robot::from_urdf_str(&arm("", "", LIMIT), Some("gripper")).unwrap_err();
    assert!(matches!(unknown_tip, RobotError::NoSuchLink { ref link, .. } if link == "gripper"));

    let mesh = r#"<collision><geometry><mesh filename="tool.stl"/></geometry></collision>"#;
    let err = Robot::from_urdf_str(&arm("", mesh, LIMIT), Some("tool")).unwrap_err();
    assert!(
        matches!(err, RobotError::BadGeometry { ref link, .. } if link == "tool"),
        "{err}"
    );
    assert!(err.to_string().contains("mesh"));

    let err = Robot::from_urdf_str(&arm("", "", ""), Some("tool")).unwrap_err();
    assert!(
        matches!(err, RobotError::BadJoint { ref joint, .. } if joint == "elbow"),
        "{err}"
    );

    let err =
        Robot::from_urdf_str(&arm(r#"<link name="stray"/>"#, "", LIMIT), Some("tool")).unwrap_err();
    assert!(err.to_string().contains("stray"), "{err}");

    let err = Robot::from_urdf_str("<robot name='x'><link", None).unwrap_err();
    assert!(matches!(err, RobotError::Urdf { .. }));
}

#[test]
fn every_link_knows_its_urdf_parent() {
    let robot = Robot::panda();
    let links = &robot.chain().links;
    let parent_of = |name: &str| {
        let link = links.iter().find(|l| l.name == name).unwrap();
        link.parent.map(|p| links[p].name.as_str())
    };
    assert_eq!(parent_of("panda_link0"), None);
    assert_eq!(parent_of("panda_link1"), Some("panda_link0"));
    assert_eq!(parent_of("panda_link7"), Some("panda_link6"));
    // Fixed and finger joints too, which kinematics folds away.
    assert_eq!(parent_of("panda_hand"), Some("panda_link8"));
    assert_eq!(parent_of("panda_hand_tcp"), Some("panda_hand"));
    assert_eq!(parent_of("panda_leftfinger"), Some("panda_hand"));
    assert_eq!(parent_of("panda_rightfinger"), Some("panda_hand"));
    assert_eq!(links.iter().filter(|l| l.parent.is_none()).count(), 1);
}
