"""Every modelling assumption thumbopt makes, with an ID, for docs/assumptions.md and run manifests.

Each entry: (id, layer, text). ``docs/assumptions.md`` lists the same IDs (a test checks it); a
study's manifest lists the ones its run relied on.
"""

from __future__ import annotations

ASSUMPTIONS: tuple[tuple[str, str, str], ...] = (
    (
        "A1",
        "model",
        "Everything above the trapezium is held at a fixed posture: wrist flexion and deviation 0 "
        "(neutral), every other non-thumb coordinate at the model file's default.",
    ),
    (
        "A2",
        "model",
        "ADD (the whole adductor pollicis, one line of action in Smutz 1998) gives both ADPt and ADPo "
        "their literature moment arms; the two heads keep separate maximal forces.",
    ),
    (
        "A3",
        "model",
        "ADPt and ADPo PCSAs are the ARMS hand-wrist model's forces divided by 50.8 N/cm^2 (1.18 and "
        "2.01 cm^2); their SDs keep ADD's 20 % coefficient of variation (0.236, 0.402 cm^2).",
    ),
    (
        "A4",
        "model",
        "Extensor hood, linear: APB adds 0.569 and ADPo 0.819 times the EPL's IP moment arm to their IP "
        "moment arm (Valero-Cuevas 2003 angles; force balance at the APB bifurcation).",
    ),
    (
        "A5",
        "model",
        "The default model's FPL wraps over its ellipsoid only between points 1-6 and over IPthumb only "
        "between points 10-11, as in the ARMS hand-wrist model (the Holzbaur file allows the whole "
        "path, which gives forced wraps on forearm segments).",
    ),
    (
        "A6",
        "model",
        "Orthogonal model: within the CMC and MP joints flexion comes before abduction; J_s keeps the "
        "tip torques about the distal phalanx's x (palmar) and y (ulnar) axes, and the axial torque about "
        "z is assumed zero: the chain can hardly make or resist an axial torque separately from a medial "
        "force (at the key posture the two load the abduction joints almost alike, so keeping z instead "
        "of x leaves J_s nearly singular). The pair is an option (studies: [orthogonal] "
        "torque_components).",
    ),
    (
        "A7",
        "model",
        "Thumb-tip point: the distal phalanx mesh vertex farthest along the IP-centre-to-centroid line, "
        "(10.386, -18.086, -7.410) mm in the distal_thumb frame.",
    ),
    (
        "A8",
        "model",
        "In OpenSim 1.9 files a CustomJoint TransformAxis with a coordinate and no function is the "
        "identity (as the SIMM originals define it; OpenSim 4 reads Constant 0).",
    ),
    (
        "A9",
        "model",
        "An intrinsic muscle without a fitted path uses the Smutz 1998 moment arms of the seed posture "
        "nearest to the sampled joint angles.",
    ),
    (
        "A10",
        "model",
        "Where a path wraps a cylinder or sphere, thumbopt uses the exact shortest path over the surface "
        "(OpenSim approximates it to 0.1 deg of tangency); on an ellipsoid, the shortest path within one "
        "plane through the two end points.",
    ),
    (
        "A11",
        "model",
        "Orthogonal model: abduction moves the tip radially (away from the index finger), as the "
        "Holzbaur cmc_abduction does at both seed postures.",
    ),
    (
        "S1",
        "study",
        "Joint-angle SDs of Valero-Cuevas 2003 (by anatomical DOF and posture) apply around the seed's "
        "Table 1 postures (experimental kinematics) and around the VC2003 postures (orthogonal).",
    ),
    (
        "S2",
        "study",
        "Joint angles outside a coordinate's range are redrawn (truncation = resample) in the shipped "
        "studies; at the lateral posture (MP flexion at its 45 deg limit) this moves the sampled MP "
        "flexion mean to about 37 deg (reported per run in the manifest).",
    ),
    (
        "S3",
        "study",
        "Model moment arms vary around the path value by Smutz 1998's SD (where Smutz has an entry); "
        "literature moment arms are Smutz mean and SD.",
    ),
    (
        "S4",
        "study",
        "Orthogonal kinematics with model moment arms: the Holzbaur paths at the Holzbaur seed posture "
        "with the same angle draws (clipped to its ranges), mapped by anatomical DOF; MP abduction, "
        "absent in Holzbaur, takes Smutz values.",
    ),
    (
        "S5",
        "study",
        "Imaging maximal forces of the extrinsic muscles vary with the PCSA's coefficient of variation; "
        "every PCSA is redrawn until positive.",
    ),
    (
        "S6",
        "study",
        "The orthogonal model's joint ranges are the Holzbaur ranges in anatomical terms; MP abduction is unbounded.",
    ),
    (
        "S7",
        "study",
        "The shipped studies limit every output tip torque (problems/max_force_tip_torques.toml): the "
        "axial torque for the 4-DOF thumb, torque_x and torque_y for the 5-DOF thumb.",
    ),
    ("S8", "study", "ADD (the whole adductor) takes ADPo's extensor-hood share."),
    (
        "S9",
        "study",
        "One random stream per (cell, posture): SeedSequence(seed, spawn_key=(simulation, posture "
        "index)); a sample counts in the summaries only when its LP answer is certified optimal.",
    ),
    (
        "S10",
        "study",
        "Valero-Cuevas 2003's validity filter (the VC2003 specs; off in the Wohlman specs): a sample is "
        "valid when its certified maximal force exceeds 0.01 N in all five directions and its palmar, "
        "dorsal, lateral and medial forces divided by its distal force lie in the subjects' range, taken "
        "as interval arithmetic on each force's mean +- 1 SD (VC2003 Table 3); VC2003 state neither number.",
    ),
    (
        "S11",
        "study",
        "Sensitivity designs only: the extensor-hood fractions of APB and ADPo (A4) vary independently, "
        "each uniformly over its nominal value x (1 +- 0.2). No source gives their variability (VC2003 "
        "measured the angles on one cadaver thumb); 0.2 is the largest half width that keeps ADPo's "
        "fraction below 1 (all of its tension). Studies keep the nominal fractions.",
    ),
    (
        "S12",
        "study",
        "Sensitivity designs: every parameter independent with its study distribution; the design's unit "
        "values are mapped through the inverse CDF of that distribution truncated to its range (the "
        "distribution of truncation by resampling), Morris levels at the probability midpoints of equal "
        "bins; a Saltelli block or Morris trajectory with an uncertified or singular row is dropped whole, "
        "and more than max_dropped_fraction (1 %) dropped stops the analysis.",
    ),
    (
        "S13",
        "study",
        "Convergence of a mean that is the same in every counted sample (0 N where the muscles cannot push "
        "the tip that way, as in a one-muscle study) has error 0 and counts as converged; with no counted "
        "sample, or a final mean of 0 from samples that differ, the relative criterion is undefined (NaN, "
        "not converged).",
    ),
    (
        "F1",
        "forcesets",
        "A feasible force set limits every output tip torque by the same limit (default 0.05 N m): the "
        "axial torque of the 4-DOF thumb, both tip torques J_s keeps for the 5-DOF thumb (x and y by "
        "default, A6), as the shipped studies' problem (S7); `inf` leaves them free.",
    ),
    (
        "F2",
        "forcesets",
        "The set at the mean parameters of a cell and posture is the study's sampling with nothing "
        "varied (every parameter at the mean of its distribution: the seed's Table 1 or VC2003 posture, "
        "path or Smutz mean moment arms, mean PCSAs and bone lengths), not the mean of the sampled values "
        "(which differs where joint angles are redrawn at a limit, S2).",
    ),
    (
        "F3",
        "forcesets",
        "The share of a set's volume that the five directions reach is that of the hull of the origin and "
        "the five LP optimal forces the solver returned; where an LP optimum is not unique, another "
        "optimal force along the same direction gives another share.",
    ),
    (
        "A12",
        "pathfit",
        "Each thumb bone (trapezium, first metacarpal, proximal and distal phalanx) is represented by the "
        "smallest capsule about its mesh's principal axis that contains the whole mesh "
        "(thumbopt/data/bone_proxies.toml); a fitted path must clear every capsule in the two seed "
        "postures (other postures are not checked). The capsule is conservative at the shafts.",
    ),
    (
        "A13",
        "pathfit",
        "The fitted points are points of the muscle's line of action inside soft-tissue boxes "
        "(thenar eminence, first web space, around the insertion), not bony attachments; connecting "
        "points on the same body join them to the nearest point of the bone capsule, or, for the "
        "adductor heads (no capitate or 3rd metacarpal mesh), to anchors placed from the model's "
        "landmarks (capitate palmar surface; palmar ridge of the distal 3rd metacarpal).",
    ),
    (
        "A14",
        "pathfit",
        "Anatomical frames: the Holzbaur carpal frames are +x radial, +y proximal, +z dorsal (read from "
        "the model's tendon positions); a thumb bone's palmar direction is its motion under anatomical "
        "flexion of its distal joint, as the tip frame's.",
    ),
    (
        "A15",
        "pathfit",
        "Fit targets: Pearlman 2004 mean vectors at his applied load (FMAX), his key posture taken as "
        "the seed's lateral posture; simulated force by the seed's eq. 2 with the IP joint rigid (3x3) "
        "and no extensor hood; the third metacarpal is welded to the capitate as in the Holzbaur file.",
    ),
    (
        "A16",
        "pathfit",
        "Bone constraint as a penalty k max(0, 0.1 mm - clearance)^2 (k = 1e4 N/mm^2), zero when the "
        "0.1 mm margin is kept; solutions may sit up to ~1 um inside the margin (clearance >= 0.099 mm).",
    ),
    (
        "A17",
        "pathfit",
        "Starts: the box centre and 15 scrambled Sobol points (seed 0); the best start that clears bone "
        "is kept; starts within 1e-3 N of its residual count as equivalent for the reported spread. "
        "The seed's stopping rule (predicted force change <= 1e-6 N) is applied to the whole residual "
        "vector (force errors and penalties) between accepted iterations.",
    ),
    (
        "A18",
        "model",
        "An .osim Coordinate without <range> has OpenSim 4's default range [-10, 10] rad (as OpenSim 4.6 "
        "reads it), so the importer's range checks never refuse an angle of it.",
    ),
)


def assumption_ids() -> tuple[str, ...]:
    return tuple(a[0] for a in ASSUMPTIONS)


def as_records(ids: tuple[str, ...] | None = None) -> list[dict[str, str]]:
    """The assumptions (all, or those with ``ids``) as dicts for JSON manifests."""
    return [{"id": i, "layer": layer, "text": t} for i, layer, t in ASSUMPTIONS if ids is None or i in ids]
