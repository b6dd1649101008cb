# Vehicle-manipulator model of the UDMP paper (Sec. 3.2), read by uvms_model.load_config.
#
# Conventions: world frame world_ned (North-East-Down), vehicle frame base_link_frd
# (Forward-Right-Down) at the centre of the hull; SI units, radians. Sources: "paper" is
# shared/paper/udmp-uvms-paper.txt; every other value is a documented choice (docs/model.md)
# where the paper is silent.
uvms_model:
  environment:
    gravity: 9.81           # m/s^2, standard gravity
    water_density: 1025.0   # kg/m^3, sea water at 15 degC, 35 psu (ITTC 2011)

  # Switch for analysis and tests; the paper's model includes added mass.
  added_mass_enabled: true

  vehicle:
    mass: 1073.0            # kg, paper Sec. 3.2
    length: 2.0             # m, hull (ellipsoid) length, paper Sec. 3.2
    diameter: 1.0           # m, width = height, paper Sec. 3.2 (prolate spheroid 2:1)
    # CB at the hull centre (symmetric hull); CG 5 cm below it for passive roll/pitch
    # stability (metacentric height of a trimmed ROV; paper silent).
    center_of_buoyancy: [0.0, 0.0, 0.0]    # m, base_link_frd
    center_of_gravity: [0.0, 0.0, 0.05]    # m, base_link_frd
    # Omitted: inertia -> uniform solid ellipsoid, m (b^2 + c^2) / 5 ... (kg m^2);
    # displaced_volume -> spheroid 4/3 pi a b^2 = 1.0472 m^3 (rho V = 1073.4 kg: neutral).
    added_mass: lamb        # Lamb's k-factors of the 2:1 spheroid (k1 0.210, k2 0.704, k' 0.239)
    # Quadratic drag 1/2 rho C_D A (Fossen 2011, Eq. 6.61):
    #   surge: C_D 0.2 (streamlined 2:1 spheroid, Hoerner 1965 Fig. 6-23), A = pi b^2 = 0.785 m^2
    #   sway/heave: cross-flow C_D 0.6 (spheroid broadside, Hoerner 1965), A = pi a b = 1.571 m^2
    #   roll: skin friction and appendages, estimate
    #   pitch/yaw: strip integral 1/2 rho C_D int 2 b(x) |x|^3 dx = 1/2 rho 0.6 * 0.267
    quadratic_drag: [80.5, 483.0, 483.0, 20.0, 82.0, 82.0]  # N s^2/m^2, N m s^2/rad^2
    # Linear (skin-friction, low-speed) drag: optional; the paper's drag is quadratic.
    linear_drag: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]            # N s/m, N m s/rad

  arm:
    # 3-dof planar arm working in the vehicle's vertical (x-z) plane, paper Sec. 3.2.
    # Mounted under the bow of the hull (paper silent): 0.7 m forward, 0.36 m down,
    # on the hull surface (0.7^2 + (0.36/0.5)^2 = 1.01).
    mount:
      origin_xyz: [0.7, 0.0, 0.36]   # m, base_link_frd
    links:
      - name: link_1
        length: 1.0          # m, paper
        radius: 0.10         # m, paper
        mass: 32.0           # kg, oil filled, paper (rho pi r^2 L = 32.2 kg: neutral)
        joint:
          name: joint_1
          axis: [0.0, 1.0, 0.0]        # body y: rotation in the vertical x-z plane
          effort_limits: [-200.0, 200.0]  # N m, paper
        added_mass_coefficient: 1.0    # -, circular section C_a (Newman 1977, Table 4.2)
        normal_drag_coefficient: 1.1   # -, circular cylinder, subcritical Re (Hoerner 1965)
        axial_drag_coefficient: 0.004  # -, turbulent skin friction at Re ~ 1e6 (ITTC 1957)
        linear_drag_coefficient: 0.0   # N s/m^2 per unit length, optional (paper: quadratic)
        quadrature_nodes: 6            # Gauss-Legendre nodes, strip drag (docs/model.md)
      - name: link_2
        length: 1.0          # m, paper
        radius: 0.08         # m, paper
        mass: 21.0           # kg, paper (rho pi r^2 L = 20.6 kg)
        joint:
          name: joint_2
          origin_xyz: [1.0, 0.0, 0.0]  # m, tip of link_1
          axis: [0.0, 1.0, 0.0]        # body y, planar arm
          effort_limits: [-100.0, 100.0]  # N m, paper
        added_mass_coefficient: 1.0    # -, as link_1
        normal_drag_coefficient: 1.1   # -, as link_1
        axial_drag_coefficient: 0.004  # -, as link_1
        linear_drag_coefficient: 0.0   # N s/m^2, as link_1
        quadrature_nodes: 6
      - name: link_3
        length: 1.0          # m, paper
        radius: 0.07         # m, paper
        mass: 16.0           # kg, paper (rho pi r^2 L = 15.8 kg)
        joint:
          name: joint_3
          origin_xyz: [1.0, 0.0, 0.0]  # m, tip of link_2
          axis: [0.0, 1.0, 0.0]        # body y, planar arm
          effort_limits: [-50.0, 50.0]    # N m, paper
        added_mass_coefficient: 1.0    # -, as link_1
        normal_drag_coefficient: 1.1   # -, as link_1
        axial_drag_coefficient: 0.004  # -, as link_1
        linear_drag_coefficient: 0.0   # N s/m^2, as link_1
        quadrature_nodes: 6
    end_effector:
      origin_xyz: [1.0, 0.0, 0.0]      # m, tip of link_3
      origin_rpy: [0.0, 0.0, 0.0]      # rad

  # 8 thrusters (paper: 4 horizontal, 4 vertical; thrusters 1 and 5 on one bracket).
  # Layout (paper silent): four brackets on the hull's horizontal mid-plane at
  # (+-0.6, +-0.45, 0) m, each carrying one horizontal thruster (vectored 45 deg, the
  # usual X layout: surge, sway and yaw from 1-4) and one vertical thruster (heave, roll,
  # pitch from 5-8). Bracket k holds thrusters k and k+4; losing any one bracket leaves
  # both groups with full rank (tested). Positive thrust pushes along `direction`.
  thrusters:
    - name: thruster_1   # bracket 1, front right, horizontal
      position: [0.6, 0.45, 0.0]          # m, base_link_frd (layout above)
      direction: [0.7071067811865476, -0.7071067811865476, 0.0]  # unit, 45 deg
      force_limits: [-400.0, 400.0]       # N, paper Sec. 3.2
      propeller_diameter: 0.2        # m, report only: C_t of the sim with K_T 0.4 (docs/report.md)
    - name: thruster_2   # bracket 2, front left, horizontal
      position: [0.6, -0.45, 0.0]         # m, base_link_frd (layout above)
      direction: [0.7071067811865476, 0.7071067811865476, 0.0]  # unit, 45 deg
      force_limits: [-400.0, 400.0]       # N, paper Sec. 3.2
      propeller_diameter: 0.2        # m, report only: C_t of the sim with K_T 0.4 (docs/report.md)
    - name: thruster_3   # bracket 3, rear right, horizontal
      position: [-0.6, 0.45, 0.0]         # m, base_link_frd (layout above)
      direction: [0.7071067811865476, 0.7071067811865476, 0.0]  # unit, 45 deg
      force_limits: [-400.0, 400.0]       # N, paper Sec. 3.2
      propeller_diameter: 0.2        # m, report only: C_t of the sim with K_T 0.4 (docs/report.md)
    - name: thruster_4   # bracket 4, rear left, horizontal
      position: [-0.6, -0.45, 0.0]        # m, base_link_frd (layout above)
      direction: [0.7071067811865476, -0.7071067811865476, 0.0]  # unit, 45 deg
      force_limits: [-400.0, 400.0]       # N, paper Sec. 3.2
      propeller_diameter: 0.2        # m, report only: C_t of the sim with K_T 0.4 (docs/report.md)
    - name: thruster_5   # bracket 1, front right, vertical
      position: [0.6, 0.45, 0.0]          # m, base_link_frd (layout above)
      direction: [0.0, 0.0, 1.0]          # unit, thrust down (+z FRD)
      force_limits: [-200.0, 200.0]       # N, paper Sec. 3.2
      propeller_diameter: 0.2        # m, report only: C_t of the sim with K_T 0.4 (docs/report.md)
    - name: thruster_6   # bracket 2, front left, vertical
      position: [0.6, -0.45, 0.0]         # m, base_link_frd (layout above)
      direction: [0.0, 0.0, 1.0]          # unit, thrust down (+z FRD)
      force_limits: [-200.0, 200.0]       # N, paper Sec. 3.2
      propeller_diameter: 0.2        # m, report only: C_t of the sim with K_T 0.4 (docs/report.md)
    - name: thruster_7   # bracket 3, rear right, vertical
      position: [-0.6, 0.45, 0.0]         # m, base_link_frd (layout above)
      direction: [0.0, 0.0, 1.0]          # unit, thrust down (+z FRD)
      force_limits: [-200.0, 200.0]       # N, paper Sec. 3.2
      propeller_diameter: 0.2        # m, report only: C_t of the sim with K_T 0.4 (docs/report.md)
    - name: thruster_8   # bracket 4, rear left, vertical
      position: [-0.6, -0.45, 0.0]        # m, base_link_frd (layout above)
      direction: [0.0, 0.0, 1.0]          # unit, thrust down (+z FRD)
      force_limits: [-200.0, 200.0]       # N, paper Sec. 3.2
      propeller_diameter: 0.2        # m, report only: C_t of the sim with K_T 0.4 (docs/report.md)
