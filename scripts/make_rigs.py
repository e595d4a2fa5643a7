#!/usr/bin/env python3
"""Generates rigs/*.json, the spine database, from the published figures below.

Run `python3 scripts/make_rigs.py` after changing a number here; the JSON files are committed (the three
built-in ones are embedded in the binary; rigs/cervical-25.json is loaded by path). Every number written
carries a `source` key that resolves in the rig's `sources` table. Each source text says what was checked
against the publication and what is an estimate. Lengths in metres, angles in degrees. See rigs/README.md.
"""
import argparse
import gzip
import io
import csv
import json
import math
import os
import statistics
import subprocess
import sys

SOURCES = {
    "WP1990": "White AA, Panjabi MM. Clinical Biomechanics of the Spine, 2nd ed. Philadelphia: Lippincott, 1990, "
              "chapter 2 (Kinematics of the spine), the tables of limits and representative values of ranges of "
              "rotation of the lower cervical, thoracic and lumbar spine: per level flexion+extension combined, "
              "lateral bending one side, axial rotation one side, the representative values used (C7-T1 9/4/2, "
              "T1-T2 4/6/9, T2-T3 4/6/8, T3-T4 4/5/8, T4-T5 and T5-T6 4/6/8, T6-T7 5/6/8, T7-T8 6/6/8, T8-T9 6/6/7, "
              "T9-T10 6/6/4, T10-T11 9/7/2, T11-T12 12/9/2, T12-L1 12/8/2, L1-L2 12/6/2, L2-L3 14/6/2, L3-L4 "
              "15/8/2, L4-L5 16/6/2, L5-S1 17/3/1). NOT verified against the book page (no copy or scan of the "
              "table was available; the table numbers are therefore not given). The thoracic axial column is the "
              "reading 9, 8, 8, 8, 8, 8, 8, 7, 4, 2, 2, 2 (T1-T2..T12-L1), recalled with its limit ranges (T6-T7 "
              "and T7-T8 limits 4-11, representative 8; T8-T9 limits 6-7, representative 7); some secondary "
              "reproductions read T6-T7, T7-T8, T8-T9 as 7, 7, 6, which lowers the 18-joint one-side axial "
              "capacity from 85 to 82 degrees. Limits are rest +- these ranges, the ranges being measured from "
              "neutral.",
    "WP1990_CERVICAL": "White AA, Panjabi MM. Clinical Biomechanics of the Spine, 2nd ed. Lippincott, 1990, chapter 2, "
                       "representative ranges of rotation of the occipito-atlanto-axial complex and the lower "
                       "cervical spine (flexion+extension combined / lateral bending one side / axial rotation one "
                       "side): C0-C1 25/5/5, C1-C2 20/5/40, C2-C3 10/10/3, C3-C4 15/11/7, C4-C5 20/11/7, C5-C6 "
                       "20/8/7, C6-C7 17/7/6. As commonly reproduced (C3-C4 to C6-C7, C1-C2 and C0-C1 agree with an "
                       "independent reproduction); not re-checked against the book page. Consistent in size with "
                       "Panjabi et al. 2001 (Spine 26(24):2692-2700, C0-C7 specimens: largest flexion at C1-C2 "
                       "12.3, largest extension at C0-C1 20.2, axial rotation at C1-C2 56.7 degrees under load). "
                       "Limits are rest +- these ranges.",
    "PEARCY1984": "Pearcy M, Portek I, Shepherd J. Three-dimensional x-ray analysis of normal movement in the lumbar "
                  "spine. Spine 9(3):294-297, 1984 (verified: biplanar radiography of asymptomatic volunteers; each "
                  "level has a total flexion+extension of about 14 degrees; every level flexes more than it extends "
                  "from upright except L5-S1, which shows no consistent pattern). The per-level mean flexion / "
                  "extension used as the flexion share of the White & Panjabi total (L1-2 8/5, L2-3 10/3, L3-4 "
                  "12/1, L4-5 13/2, L5-S1 9/5 degrees) are the paper's table as commonly reproduced, not re-checked "
                  "against the paper.",
    "THORACIC_SPLIT": "Estimate, not a published value: thoracic and cervicothoracic levels split White & Panjabi's "
                      "flexion+extension total 60:40 (flexion 0.6 of the total). White & Panjabi give only the "
                      "combined range per level and no per-level thoracic split was found; 60:40 was chosen as "
                      "the smallest round split that makes flexion exceed extension at every level, as the "
                      "lumbar levels of Pearcy et al. 1984 do (their L1-L2..L4-L5 flexion shares are 0.62-0.92).",
    "CERVICAL_SPLIT": "Estimate: cervical levels C0-C1 to C6-C7 split the White & Panjabi flexion+extension total "
                      "50:50. Published per-level splits disagree (loaded specimens in Panjabi et al. 2001 extend "
                      "far more than they flex at C0-C1), so no split is claimed.",
    "KYPHOSIS": "Thoracic kyphosis T1-T12 taken as 40 degrees, within the normal range usually quoted (about 20-45 "
                "degrees Cobb; Spine Secrets gives T2-T12 30-50 degrees), apex at T6-T7 (in a radiographic study of 885 "
                "normal subjects, synapse.koreamed.org/articles/1122721, T3-T10 Cobb 17-34 degrees, the apical "
                "vertebra was most often T6, then T7 and T5). The 40 degrees itself is a round estimate. Distributed over T1_T2..T11_T12 as a triangle "
                "1:2:3:4:5:6:5:4:3:2:1 peaking at T6_T7 (the triangle is an estimate).",
    "LORDOSIS": "Standing lumbar lordosis T12-S1 49.8 +- 11.2 degrees, of which L4-S1 34.2 +- 8.3 degrees; local "
                "lordosis increases level by level towards S1 (PMC6680033: prospective radiographic study of 627 "
                "asymptomatic volunteers, verified in the abstract). Per-level split (estimate, no per-level means were verified): "
                "the 15.6 degrees above L4 spread 1:2:3:4 over T12_L1, L1_L2, L2_L3, L3_L4 (1.56, 3.12, 4.68, 6.24) "
                "and the 34.2 degrees of L4-S1 spread 5:6 over L4_L5, L5_S1 (15.55, 18.65).",
    "CERVICAL_LORDOSIS": "Cervical lordosis C2-C7 (Cobb) 12.71 degrees, 95% CI 6.59-18.84, meta-analysis of 21 "
                         "studies, 15,364 asymptomatic people (Guo GM et al. Cervical lordosis in asymptomatic "
                         "individuals: a meta-analysis. J Orthop Surg Res 13:147, 2018, PMC6003173). Spread evenly "
                         "over C2_C3..C6_C7 (2.542 degrees of extension each; the even split is an estimate).",
    "REST_ZERO": "Estimate: no per-level rest angle was found; the rest flexion is 0 at C7-T1 (and at C0-C1 and "
                 "C1-C2 in the cervical rig, whose upper-cervical lordosis is not modelled).",
    "PANJABI1991": "Panjabi MM, Takata K, Goel V, Federico D, Oxland T, Duranceau J, Krag M. Thoracic human vertebrae: "
                   "quantitative three-dimensional anatomy. Spine 16(8):888-901, 1991 (verified citation: 144 "
                   "vertebrae, means per level). Size = (upper end-plate width, posterior body height, upper "
                   "end-plate depth) at anchors T1 (27.0, 14.5, 16.5), T6 (30.5, 17.5, 24.5), T12 (40.0, 22.5, 29.5) "
                   "mm, linearly interpolated between anchors. The anchor values are approximate readings of the "
                   "paper's tables, not re-checked against them in this revision.",
    "PANJABI1992": "Panjabi MM et al. Human lumbar vertebrae: "
                   "quantitative three-dimensional anatomy. Spine 17(3):299-306, 1992. Size = (upper end-plate "
                   "width, posterior body height, upper end-plate depth) at anchors L1 (42.0, 24.5, 32.0), L3 (46.0, "
                   "25.5, 34.0), L5 (50.0, 25.0, 35.0) mm, L2 and L4 interpolated. Approximate readings of the "
                   "paper's tables, not re-checked against them in this revision.",
    "CERVICAL_BODY": "Estimate for the cervical bodies (width, height, depth) mm: C1 (atlas, no body: anterior arch) "
                     "(18, 10, 10), C2 (17, 22, 15), C3 (16, 14, 15.5), C4 (17, 13.5, 16), C5 (18, 13.5, 16), C6 "
                     "(20, 14, 16.5), C7 (22, 15, 17). Chosen to agree with Gilad I, Nissan M, Sagittal evaluation "
                     "of elemental geometrical dimensions of human vertebrae, J Anat 143:115-120, 1985 (157 men: C3-"
                     "C7 bodies deeper than high, C2 higher than deep, C7 the longest and C3 the shortest), and in "
                     "size with Panjabi et al., Cervical human vertebrae, Spine 16(8):861-869, 1991; the numbers "
                     "themselves are not taken from either table.",
    "KUNKEL2011": "Kunkel ME et al. Morphometric analysis of the "
                  "relationships between intervertebral disc and vertebral body heights: an anatomical and "
                  "radiographic study of the human thoracic spine. J Anat 219(3):375-387, 2011 (verified: 72 "
                  "segments of 30 donors; thoracic disc thickness 4.5 to 7.2 mm, the middle height about 22.7% "
                  "greater). Disc heights 4.5 mm at T1-T2 rising linearly to 7.2 mm at T11-T12 (assigning the "
                  "range ends to the ends of the thoracic spine is an estimate; Fletcher et al. 2015, Eur Spine J, "
                  "also find thoracic discs growing caudally from T4-T5). C7-T1 taken as 4.5 mm (estimate).",
    "LUMBAR_DISC": "Lumbar disc heights (mean midsagittal disc height, MRI of 106 asymptomatic adults): L1-L2 "
                   "8.37, L2-L3 9.64, L3-L4 10.71, L4-L5 11.44, L5-S1 10.56 mm (Shukri IG, Mahmood KA, "
                   "Abdulrahman SA. A morphometric study of the lumbar spine in asymptomatic subjects in Sulaimani "
                   "city by magnetic resonance imaging. J Sulaimani Med Coll 3(1), 2013, doi:10.17656/jsmc.10028; "
                   "values from the abstract). The tallest disc is L4-L5 and L5-S1 is lower, as in 'The physiological "
                   "pattern of lumbar intervertebral disk height', RoFo 167(1):11, 1997 (radiographs of 146 men and "
                   "65 women: height increases from L1/L2 to L4/L5 and is constant or lower at L5/S1; authors not "
                   "checked) and in Mansur DI, Shrestha P, Maskey S, Sharma K, Karki S, Kisiju T, Morphometric study "
                   "of lumbar intervertebral spaces (discs) by using MRI, J Lumbini Med Coll (106 MRI scans: middle "
                   "height 7.89 mm at L1-L2 rising to 11.96 mm at L4-L5, 11.10 mm at L5-S1). T12-L1 (7.785 mm) is an estimate: midway between the thoracic T11-T12 "
                   "value (7.2 mm) and L1-L2.",
    "CERVICAL_DISC": "Estimate: no intervertebral disc at C0-C1 and C1-C2 (synovial joints; disk_height 0); C2-C3 "
                     "4.0 mm rising to 5.0 mm at C5-C6 and C6-C7 (mid-range of published radiographic cervical disc "
                     "heights; not taken from a specific table).",
    "AXIS": "Flexion axis of the thoracic joints (C7-T1..T11-T12): 25% of the disk height above the lower end "
            "plate, 15% of the lower body depth behind its centre. The paper (Monheit & Badler 1991, after Louis "
            "1983) places it in the posterior half of the disk, closer to the lower vertebra; the fractions 0.25 / "
            "0.15 are an estimate of that description (no per-level thoracic axis was found).",
    "LUMBAR_AXIS": "Flexion axis of the lumbar joints (T12-L1..L5-S1): in the lower vertebra, 30% of the disk height "
                   "below its upper end plate (about 2.5-3.5 mm) and 15% of its body depth behind the body centre. "
                   "Pearcy MJ, Bogduk N. Instantaneous axes of rotation of the lumbar intervertebral joints. Spine "
                   "13(9):1033-1041, 1988 (verified in the abstract: lateral radiographs of ten normal subjects; the "
                   "axes fall within a small range of a mean location at each level; only the axis for flexion "
                   "from extension can be plotted with confidence). That the mean axes lie at or just below the "
                   "upper end plate of the lower vertebra, in its posterior half, is recalled from the paper's "
                   "figures, not re-measured; the fractions -0.3 / 0.15 are an estimate of that location, the same "
                   "at every lumbar level.",
    "CERVICAL_AXIS": "Flexion axis of C2-C3..C6-C7: inside the lower vertebral body, below its upper end plate by "
                     "1.5 (C2-C3), 1.25, 1.0, 0.75 and 0.5 (C6-C7) disk heights (about 6 mm at C2-C3 to 2.5 mm at "
                     "C6-C7), 10% of the body depth behind its centre. Amevo B, Worth D, Bogduk N. Instantaneous "
                     "axes of rotation of the typical cervical motion segments: a study in normal volunteers. Clin "
                     "Biomech 6(2):111-117, 1991 (flexion-extension radiographs of 40 normal subjects; verified in "
                     "the abstract) place the axes in the lower vertebral body, low in it at C2-C3 and closer to "
                     "the disc at the lower levels (recalled, not re-checked); the per-level heights are an estimate "
                     "encoding that trend. C0-C1 and C1-C2 have no disc: the axis is on the upper surface of C1 / "
                     "C2 at the body centre (estimate).",
    "BACK": "Estimate: vertebral body centre to back skin = half the T7 body depth + 60 mm (posterior elements and "
            "soft tissue at a 1.69 m stature, scaled with stature).",
    "SCALED": "Vertebral body sizes and disk heights (the sources above) are multiplied by the rig's stature over its "
              "ANSUR II sample's mean stature (anthropometric scaling, Grosso, Quach & Badler 1989, the paper's "
              "reference 3).",
    "ANSUR2": "Gordon CC, Blackwell CL, Bradtmiller B, Parham JL, Barrientos P, Paquette SP, Corner BD, Carson JM, "
              "Venezia JC, Rockwell BM, Mucher M, Kristensen S. 2012 Anthropometric Survey of U.S. Army Personnel: "
              "Methods and Summary Statistics. NATICK/TR-15/007, U.S. Army Natick Soldier RD&E Center, 2014; the "
              "survey's public measurement files ANSUR_II_MALE_Public.csv (4082 men) and ANSUR_II_FEMALE_Public.csv "
              "(1986 women), rows unweighted (the report's summary statistics are weighted to the Army population "
              "and differ by about 1%). Means, percentiles and least-squares regressions m = intercept + "
              "per_stature * stature + per_kg * weight computed from these files by scripts/make_rigs.py.",
    "COUPLING_LUMBAR": "Axial rotation coupled to lateral bending, T12-L1..L5-S1: ten lumbar specimens (T12-S1, "
                       "33.8 +- 11.1 years) under pure 6 Nm lateral bending moments; primary lateral bending 3.0 "
                       "degrees at T12-L1 rising to 4.9 at L4-L5 and 3.4 at L5-S1; coupled axial rotation 1.5 "
                       "degrees at T12-L1 decreasing to 0.2 at L5-S1, contralateral to the bending at every level "
                       "except L5-S1 (Normal coupling behavior between axial rotation and lateral bending in the "
                       "lumbar spine. Biomed Sci Instrum 45:131-136, 2009, Medical College of Wisconsin, PMID "
                       "19369752; verified in the abstract, authors not checked). Ratios (coupled axial / primary "
                       "lateral): T12-L1 1.5/3.0 = +0.5 and L5-S1 0.2/3.4 = -0.059 (ipsilateral) from the abstract; "
                       "L1-L2..L4-L5 are an estimate, the coupled rotation interpolated linearly from 1.5 to 0.2 "
                       "over T12-L1..L5-S1 and the primary bending from 3.0 to 4.9 over T12-L1..L4-L5 (the abstract "
                       "gives only the ends). Sign in the rig's axes: positive lateral bends right, positive axial "
                       "turns the front left, so contralateral coupling is a positive ratio.",
    "COUPLING_CERVICAL": "Axial rotation coupled to lateral bending, C2-C3..C7-T1: to the same side as the bending at "
                         "every lower cervical level (Cook C, Hegedus E, Showalter C, Sizer PS. Coupling behavior of "
                         "the cervical spine: a systematic review of the literature. J Manipulative Physiol Ther "
                         "29(7):570-575, 2006: 100% agreement among the 3-D studies for C2-C3 and below; verified in "
                         "the abstract). Magnitude: White & Panjabi 1990 (chapter 2, coupling in the lower cervical "
                         "spine, after Lysell 1969) give about 2 degrees of axial rotation for every 3 of lateral "
                         "bending at C2 and 1 for every 7.5 at C7, recalled, not checked against the book; taken as "
                         "-0.667 at C2-C3 and -0.133 at C7-T1 with C3-C4..C6-C7 interpolated linearly (estimate). "
                         "Negative = ipsilateral in the rig's axes.",
    "COUPLING_UPPER_CERVICAL": "No coupling at C0-C1 and C1-C2 (ratio 0): the coupling direction of the upper "
                               "cervical segments varies between studies (Cook et al. 2006, J Manipulative Physiol "
                               "Ther 29(7):570-575, verified in the abstract), so no sign is claimed.",
    "COUPLING_THORACIC": "No coupling at T1-T2..T11-T12 (ratio 0): no consistent thoracic coupling pattern across "
                         "eight in vivo and in vitro studies, which showed ipsilateral, contralateral or mixed "
                         "behaviour (Sizer PS, Brismee JM, Cook C. Coupling behavior of the thoracic spine: a "
                         "systematic review of the literature. J Manipulative Physiol Ther 30(5):390-399, 2007; "
                         "verified in the abstract).",
    "POSTURE_CERVICAL": "Axial range of C2-C3..C6-C7 shrinking with flexion, to none at the flexion limit "
                        "(axial_shrink_at_flexion_limit 1.0): the cervical flexion-rotation test holds the neck in "
                        "end-range flexion because that limits the rotation of the mid and lower cervical spine, "
                        "isolating C1-C2, with a normal range of about 44 degrees to each side (Hall T, Robinson K. "
                        "The flexion-rotation test and active cervical mobility. Man Ther 9(4):197-202, 2004, as "
                        "reproduced by clinical test references; the 44 degrees verified in such a reproduction, "
                        "not in the paper). With White & Panjabi's C0-C1 and C1-C2 ranges (5 + 40 degrees) left "
                        "whole, this rig turns the head 45 degrees each side with the neck fully flexed; the linear "
                        "shrink in between is an estimate.",
    "POSTURE_TRUNK": "Axial range of the thoracic and lumbar joints (C7-T1..L5-S1) shrinking by 5% at the flexion "
                     "limit (axial_shrink_at_flexion_limit 0.05): trunk rotation decreased by 5% (1.9 degrees) when "
                     "the spine was flexed at 45 degrees of forward trunk inclination (Montgomery T, Boocock M, Hing "
                     "W. The effects of spinal posture and pelvic fixation on trunk rotation range of motion. Clin "
                     "Biomech 26:707-712, 2011; verified in the abstract), and mid-thoracic rotation range was "
                     "significantly smaller from end-range flexion than from neutral (Edmondston SJ et al., J "
                     "Manipulative Physiol Ther 30(3):193-199, 2007; verified in the abstract, magnitude not in "
                     "it). Taking the 5% as the loss at every joint's flexion limit, linear in between, is an "
                     "estimate (the subjects' flexed posture need not reach every joint's limit).",
}

THORACOLUMBAR_JOINTS = (["C7_T1"] + [f"T{i}_T{i+1}" for i in range(1, 12)] + ["T12_L1"]
                        + [f"L{i}_L{i+1}" for i in range(1, 5)] + ["L5_S1"])
CERVICAL_JOINTS = ["C0_C1"] + [f"C{i}_C{i+1}" for i in range(1, 7)]
ORDER = [f"C{i}" for i in range(1, 8)] + [f"T{i}" for i in range(1, 13)] + [f"L{i}" for i in range(1, 6)] + ["S1"]

# White & Panjabi 1990 representative ranges: (flexion+extension, lateral one side, axial one side).
WP = {
    "C7_T1": (9, 4, 2), "T1_T2": (4, 6, 9), "T2_T3": (4, 6, 8), "T3_T4": (4, 5, 8), "T4_T5": (4, 6, 8),
    "T5_T6": (4, 6, 8), "T6_T7": (5, 6, 8), "T7_T8": (6, 6, 8), "T8_T9": (6, 6, 7), "T9_T10": (6, 6, 4),
    "T10_T11": (9, 7, 2), "T11_T12": (12, 9, 2), "T12_L1": (12, 8, 2), "L1_L2": (12, 6, 2), "L2_L3": (14, 6, 2),
    "L3_L4": (15, 8, 2), "L4_L5": (16, 6, 2), "L5_S1": (17, 3, 1),
}
WP_CERVICAL = {
    "C0_C1": (25, 5, 5), "C1_C2": (20, 5, 40), "C2_C3": (10, 10, 3), "C3_C4": (15, 11, 7), "C4_C5": (20, 11, 7),
    "C5_C6": (20, 8, 7), "C6_C7": (17, 7, 6),
}
# Pearcy 1984 flexion/extension per lumbar level; flexion share of the total.
PEARCY = {"L1_L2": (8, 5), "L2_L3": (10, 3), "L3_L4": (12, 1), "L4_L5": (13, 2), "L5_S1": (9, 5)}


def ranges(j):
    """(total flex+ext, lateral, axial, limits source key) of joint j."""
    if j in WP_CERVICAL:
        return WP_CERVICAL[j] + ("WP1990_CERVICAL",)
    return WP[j] + ("WP1990",)


def flexion_share(j):
    if j in PEARCY:
        f, e = PEARCY[j]
        return f / (f + e), "PEARCY1984"
    if j in WP_CERVICAL:
        return 0.5, "CERVICAL_SPLIT"
    return 0.6, "THORACIC_SPLIT"


# Lumbar lordosis (PMC6680033): 49.8 deg T12-S1, 34.2 deg L4-S1; split as the LORDOSIS source says.
LL_TOTAL, LL_L4S1 = 49.8, 34.2
_upper = ["T12_L1", "L1_L2", "L2_L3", "L3_L4"]
LUMBAR_REST = {j: -(LL_TOTAL - LL_L4S1) * w / 10.0 for j, w in zip(_upper, [1, 2, 3, 4])}
LUMBAR_REST.update({"L4_L5": -LL_L4S1 * 5 / 11.0, "L5_S1": -LL_L4S1 * 6 / 11.0})
CERVICAL_LORDOSIS = 12.71  # C2-C7 Cobb, Guo et al. 2018
THORACIC = [f"T{i}_T{i+1}" for i in range(1, 12)]
TRIANGLE = [1, 2, 3, 4, 5, 6, 5, 4, 3, 2, 1]  # T1_T2 .. T11_T12, apex T6_T7


def rest_flexion(j):
    if j in THORACIC:
        return 40.0 * TRIANGLE[THORACIC.index(j)] / sum(TRIANGLE), "KYPHOSIS"
    if j in LUMBAR_REST:
        return LUMBAR_REST[j], "LORDOSIS"
    if j in ("C2_C3", "C3_C4", "C4_C5", "C5_C6", "C6_C7"):
        return -CERVICAL_LORDOSIS / 5.0, "CERVICAL_LORDOSIS"
    return 0.0, "REST_ZERO"


LUMBAR_LEVELS = ["T12_L1", "L1_L2", "L2_L3", "L3_L4", "L4_L5", "L5_S1"]
LOWER_CERVICAL = ["C2_C3", "C3_C4", "C4_C5", "C5_C6", "C6_C7", "C7_T1"]


def coupling(j):
    """(axial per lateral, source key) of joint j; see the COUPLING_* sources."""
    if j in LUMBAR_LEVELS:
        k = LUMBAR_LEVELS.index(j)
        axial = 1.5 + (0.2 - 1.5) * k / 5.0
        lateral = 3.4 if j == "L5_S1" else 3.0 + (4.9 - 3.0) * k / 4.0
        sign = -1.0 if j == "L5_S1" else 1.0
        return round(sign * axial / lateral, 4), "COUPLING_LUMBAR"
    if j in LOWER_CERVICAL:
        k = LOWER_CERVICAL.index(j)
        return round(-(2.0 / 3.0 + (1.0 / 7.5 - 2.0 / 3.0) * k / 5.0), 4), "COUPLING_CERVICAL"
    if j in ("C0_C1", "C1_C2"):
        return 0.0, "COUPLING_UPPER_CERVICAL"
    return 0.0, "COUPLING_THORACIC"


def posture_limits(j):
    """(axial shrink at the flexion limit, source key) of joint j; see the POSTURE_* sources."""
    if j in ("C0_C1", "C1_C2"):
        return None, None
    if j in LOWER_CERVICAL[:-1]:
        return 1.0, "POSTURE_CERVICAL"
    return 0.05, "POSTURE_TRUNK"


def lerp_table(table, name):
    """Piecewise-linear interpolation over vertebra index between anchor levels."""
    keys = sorted(table, key=ORDER.index)
    i = ORDER.index(name)
    for a, b in zip(keys, keys[1:]):
        ia, ib = ORDER.index(a), ORDER.index(b)
        if ia <= i <= ib:
            t = (i - ia) / (ib - ia)
            return [x + t * (y - x) for x, y in zip(table[a], table[b])]
    raise KeyError(name)


# Vertebral body (width, height, depth) in mm at anchor levels.
BODY = {"T1": (27.0, 14.5, 16.5), "T6": (30.5, 17.5, 24.5), "T12": (40.0, 22.5, 29.5),
        "L1": (42.0, 24.5, 32.0), "L3": (46.0, 25.5, 34.0), "L5": (50.0, 25.0, 35.0)}
CERVICAL_BODY = {"C1": (18.0, 10.0, 10.0), "C2": (17.0, 22.0, 15.0), "C3": (16.0, 14.0, 15.5),
                 "C4": (17.0, 13.5, 16.0), "C5": (18.0, 13.5, 16.0), "C6": (20.0, 14.0, 16.5),
                 "C7": (22.0, 15.0, 17.0)}
# Disc heights (mm) keyed by the lower vertebra of the joint, with their source.
DISC = {"T1": 4.5, "T2": 4.5, "T12": 7.2}
LUMBAR_DISC = {"L1": (7.2 + 8.37) / 2, "L2": 8.37, "L3": 9.64, "L4": 10.71, "L5": 11.44, "S1": 10.56}
CERVICAL_DISC = {"C1": 0.0, "C2": 0.0, "C3": 4.0, "C4": 4.333, "C5": 4.667, "C6": 5.0, "C7": 5.0}


def disc(lower):
    """(disc height mm, source key) of the joint whose lower vertebra is `lower`."""
    if lower in CERVICAL_DISC:
        return CERVICAL_DISC[lower], "CERVICAL_DISC"
    if lower in LUMBAR_DISC:
        return LUMBAR_DISC[lower], "LUMBAR_DISC"
    h = lerp_table({k: (v,) for k, v in DISC.items()}, lower)[0]
    return h, ("KUNKEL2011" if lower.startswith("T") else "LUMBAR_DISC")


def body(v):
    if v in CERVICAL_BODY:
        return CERVICAL_BODY[v], "CERVICAL_BODY"
    return lerp_table(BODY, v), ("PANJABI1991" if v.startswith("T") else "PANJABI1992")


def axis(j):
    if j in ("C0_C1", "C1_C2"):
        return {"height": 0.0, "depth": 0.0}, "CERVICAL_AXIS"
    if j in CERVICAL_AXIS_HEIGHT:
        return {"height": CERVICAL_AXIS_HEIGHT[j], "depth": 0.1}, "CERVICAL_AXIS"
    if j == "T12_L1" or j.startswith("L"):
        return {"height": -0.3, "depth": 0.15}, "LUMBAR_AXIS"
    return {"height": 0.25, "depth": 0.15}, "AXIS"


CERVICAL_AXIS_HEIGHT = {"C2_C3": -1.5, "C3_C4": -1.25, "C4_C5": -1.0, "C5_C6": -0.75, "C6_C7": -0.5}



# ---------------------------------------------------------------------------------------------------------------
# Anthropometry from the ANSUR II public data files.
# ---------------------------------------------------------------------------------------------------------------
# Rig field -> ANSUR II column (lengths in mm in the files, metres in the rig). The order is the rig's.
MEASUREMENTS = [
    ("shoulder_breadth", "biacromialbreadth"),
    ("bideltoid_breadth", "bideltoidbreadth"),
    ("chest_breadth", "chestbreadth"),
    ("chest_depth", "chestdepth"),
    ("chest_circumference", "chestcircumference"),
    ("waist_breadth", "waistbreadth"),
    ("waist_depth", "waistdepth"),
    ("waist_circumference", "waistcircumference"),
    ("hip_breadth", "hipbreadth"),
    ("hip_depth", "buttockdepth"),
    ("buttock_circumference", "buttockcircumference"),
    ("neck_circumference_base", "neckcircumferencebase"),
    ("cervicale_height", "cervicaleheight"),
    ("acromial_height", "acromialheight"),
    ("chest_height", "chestheight"),
    ("waist_height", "waistheightomphalion"),
    ("iliocristale_height", "iliocristaleheight"),
    ("buttock_height", "buttockheight"),
    ("crotch_height", "crotchheight"),
]
ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def default_ansur_dir():
    """`../shared/data/ansur2` beside the repository (for a git worktree, beside its main checkout too)."""
    candidates = [os.path.join(ROOT, "..", "shared", "data", "ansur2")]
    try:
        common = subprocess.run(["git", "-C", ROOT, "rev-parse", "--path-format=absolute", "--git-common-dir"],
                                capture_output=True, text=True, check=True).stdout.strip()
        candidates.append(os.path.join(os.path.dirname(common), "..", "shared", "data", "ansur2"))
    except (OSError, subprocess.CalledProcessError):
        pass
    for c in candidates:
        if os.path.exists(os.path.join(c, "ANSUR_II_MALE_Public.csv")):
            return os.path.normpath(c)
    return os.path.normpath(candidates[0])


FILES = (("male", "ANSUR_II_MALE_Public.csv"), ("female", "ANSUR_II_FEMALE_Public.csv"))
EXTRACT = os.path.join(ROOT, "rigs", "ansur", "ansur2_torso.csv.gz")


def columns():
    """The ANSUR II columns the rigs use, in extract order."""
    return ["stature", "weightkg"] + [c for _, c in MEASUREMENTS]


def rows_of(sex, raw):
    """Rows {column: float} in mm (weight in kg) from raw rows {column: text} of one sex."""
    data = []
    for r in raw:
        row = {c: float(r[c]) for c in columns()}
        row["weightkg"] /= 10.0  # the files hold tenths of a kilogram
        data.append(row)
    return data


def raw_ansur(directory):
    """{sex: raw rows} from the survey's public measurement files."""
    out = {}
    for sex, fname in FILES:
        with open(os.path.join(directory, fname), newline="", encoding="latin-1") as f:
            out[sex] = list(csv.DictReader(f))
    return out


def load_ansur(directory):
    """{sex: list of rows}, each row {column: float} in mm (weight in kg), from the public files."""
    return {sex: rows_of(sex, raw) for sex, raw in raw_ansur(directory).items()}


def extract_bytes(directory):
    """The checked-in extract (every subject's sex and the columns the rigs use, as the files give them,
    male file first) as deterministic gzip bytes."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["sex"] + columns())
    for sex, raw in raw_ansur(directory).items():
        for r in raw:
            w.writerow([sex] + [r[c] for c in columns()])
    return gzip.compress(buf.getvalue().encode("utf-8"), 9, mtime=0)


def load_extract(path=EXTRACT):
    """{sex: list of rows} as load_ansur gives them, from the checked-in extract."""
    with gzip.open(path, "rt", encoding="utf-8", newline="") as f:
        raw = list(csv.DictReader(f))
    return {sex: rows_of(sex, [r for r in raw if r["sex"] == sex]) for sex, _ in FILES}


def solve3(m, v):
    """Solves the 3x3 system m x = v by Gaussian elimination with partial pivoting."""
    a = [list(row) + [b] for row, b in zip(m, v)]
    for i in range(3):
        p = max(range(i, 3), key=lambda r: abs(a[r][i]))
        a[i], a[p] = a[p], a[i]
        for r in range(3):
            if r != i:
                f = a[r][i] / a[i][i]
                a[r] = [x - f * y for x, y in zip(a[r], a[i])]
    return [a[i][3] / a[i][i] for i in range(3)]


def wls(xs, ys, ws):
    """Weighted least squares y = b0 + b1 x1 (+ b2 x2): returns (coefficients, R^2, residual SD).
    xs: list of predictor tuples; ws: weights (each sex's rows weighted 1/n_sex in the pooled sample)."""
    k = len(xs[0]) + 1
    rows = [(1.0,) + tuple(x) for x in xs]
    m = [[sum(w * r[i] * r[j] for r, w in zip(rows, ws)) for j in range(k)] for i in range(k)]
    v = [sum(w * r[i] * y for r, y, w in zip(rows, ys, ws)) for i in range(k)]
    if k == 2:
        det = m[0][0] * m[1][1] - m[0][1] * m[1][0]
        coef = [(v[0] * m[1][1] - m[0][1] * v[1]) / det, (m[0][0] * v[1] - m[1][0] * v[0]) / det]
    else:
        coef = solve3(m, v)
    wsum = sum(ws)
    ybar = sum(w * y for y, w in zip(ys, ws)) / wsum
    res = [y - sum(c * x for c, x in zip(coef, r)) for r, y in zip(rows, ys)]
    ss_res = sum(w * e * e for e, w in zip(res, ws))
    ss_tot = sum(w * (y - ybar) ** 2 for y, w in zip(ys, ws))
    n = len(ys)
    sd = math.sqrt(ss_res / wsum * n / (n - k))
    return coef, 1.0 - ss_res / ss_tot, sd


def sample(data, sex):
    """(rows, weights) of a sample: one sex, or 'pooled' = both sexes with equal total weight."""
    if sex == "pooled":
        rows = data["male"] + data["female"]
        ws = [1.0 / len(data["male"])] * len(data["male"]) + [1.0 / len(data["female"])] * len(data["female"])
        return rows, ws
    return data[sex], [1.0] * len(data[sex])


_MODELS = {}


def body_model(data, sex):
    """The regressions of one sample, in the rig's units (metres, kilograms); computed once per sample."""
    if sex not in _MODELS:
        _MODELS[sex] = _body_model(data, sex)
    return _MODELS[sex]


def _body_model(data, sex):
    rows, ws = sample(data, sex)
    st_ = [r["stature"] / 1000.0 for r in rows]
    wt = [r["weightkg"] for r in rows]
    (w0, w1), w_r2, w_sd = wls([(s,) for s in st_], wt, ws)
    model = {
        "sample": sex,
        "count": len(rows),
        "stature_range": [min(st_), max(st_)],
        "weight_range": [min(wt), max(wt)],
        "weight_on_stature": {"intercept": round(w0, 4), "per_stature": round(w1, 4), "r2": round(w_r2, 4),
                              "sd": round(w_sd, 3)},
        "measurements": {},
    }
    stats = {}
    for field, col in MEASUREMENTS:
        y = [r[col] / 1000.0 for r in rows]
        (a, b, c), r2, sd = wls(list(zip(st_, wt)), y, ws)
        _, r2_s, sd_s = wls([(s,) for s in st_], y, ws)
        model["measurements"][field] = {
            "column": col, "intercept": round(a, 6), "per_stature": round(b, 6), "per_kg": round(c, 8),
            "r2": round(r2, 4), "sd": round(sd, 5), "range": [min(y), max(y)]}
        stats[field] = {"r2_stature": r2_s, "sd_stature": sd_s}
    means = {"stature": weighted_mean(st_, ws), "weight": weighted_mean(wt, ws)}
    return model, stats, means


def weighted_mean(v, ws):
    return sum(x * w for x, w in zip(v, ws)) / sum(ws)


def predict(model, field, stature, weight):
    m = model["measurements"][field]
    return m["intercept"] + m["per_stature"] * stature + m["per_kg"] * weight


def weight_at(model, stature):
    w = model["weight_on_stature"]
    return w["intercept"] + w["per_stature"] * stature


def percentile(data, sex, column, p):
    """The p-th percentile of a column (linear interpolation between order statistics, R type 7)."""
    return statistics.quantiles([r[column] for r in data[sex]], n=100, method="inclusive")[p - 1]


def subject(data, model, means, sex, which):
    """Stature (m), body weight (kg) and the sentence that says where they come from, for 'mean' or ('P', p)."""
    if which == "mean":
        stature_m, weight = means["stature"], means["weight"]
        what = (f"stature {stature_m * 1000:.1f} mm and body weight {weight:.2f} kg are the {SEX_TEXT[sex]} means; "
                f"every other measurement is the {sex} regression on stature and weight at them (a least-squares fit "
                f"passes through the means, so each equals the {SEX_TEXT[sex]} mean of that column)")
        return stature_m, weight, what
    p = which[1]
    stature_m = percentile(data, sex, "stature", p) / 1000.0
    weight = weight_at(model, stature_m)
    what = (f"stature {stature_m * 1000:.1f} mm is the {p}th percentile of the {sex} sample (linear interpolation "
            f"between order statistics); body weight {weight:.2f} kg is the {sex} regression of weight on stature "
            f"at that stature (weight_on_stature); every other measurement is the {sex} regression on stature and "
            f"weight (model.measurements) at them")
    return stature_m, weight, what


def joint_record(j, k, rom_scale, rom_source):
    """One joint of the rig: limits, rest, disk height (scaled by k), flexion axis, coupling, posture limits."""
    total, lat, axi, range_src = ranges(j)
    share, split_src = flexion_share(j)
    rest, rest_src = rest_flexion(j)
    flex, ext = total * share * rom_scale, total * (1 - share) * rom_scale
    d, disc_src = disc(j.split("_")[1])
    fa, axis_src = axis(j)
    limits_src = "+".join(([range_src] if not rom_source else [range_src, "ROM_SCALE"]) + [split_src])
    record = {
        "name": j,
        "limits": {"flexion": [round(rest - ext, 4), round(rest + flex, 4)],
                   "axial": [round(-axi * rom_scale, 4), round(axi * rom_scale, 4)],
                   "lateral": [round(-lat * rom_scale, 4), round(lat * rom_scale, 4)]},
        "rest": {"flexion": round(rest, 4), "axial": 0.0, "lateral": 0.0},
        "disk_height": round(d / 1000.0 * k, 5),
        "flexion_axis": fa,
        "source": {"limits": limits_src, "rest": rest_src, "disk_height": disc_src, "flexion_axis": axis_src},
    }
    ratio, coupling_src = coupling(j)
    record["coupling"] = {"axial_per_lateral": ratio, "source": coupling_src}
    shrink, posture_src = posture_limits(j)
    if shrink is not None:
        record["posture_limits"] = {"axial_shrink_at_flexion_limit": shrink, "source": posture_src}
    return record


def vertebra_records(joints, k):
    """The vertebra above each joint but the top one: width, height, depth (m, scaled by k)."""
    vertebrae = []
    for j in joints[:-1]:
        v = j["name"].split("_")[1]
        (w, h, dd), src = body(v)
        vertebrae.append({"name": v, "size": [round(w / 1000 * k, 5), round(h / 1000 * k, 5), round(dd / 1000 * k, 5)],
                          "source": src})
    return vertebrae


def anthropometry_record(model, names, joints, vertebrae, stature_m, weight, k):
    """Stature, weight, the ANSUR II measurements at them, and the heights the stacked column implies."""
    def column(js, vs):
        return sum(j["disk_height"] for j in js) + sum(v["size"][1] for v in vs)
    first_tl = names.index("C7_T1")
    tl_column = column(joints[first_tl:], [v for v in vertebrae if not v["name"].startswith("C")])
    cervical_column = column(joints[:first_tl], [v for v in vertebrae if v["name"].startswith("C")])
    measured = {f: round(predict(model, f, stature_m, weight), 5) for f, _ in MEASUREMENTS}
    t7 = next(v for v in vertebrae if v["name"] == "T7")
    return {
        "stature": round(stature_m, 5),
        "weight_kg": round(weight, 3),
        "sacrum_height": round(measured["cervicale_height"] - tl_column, 5),
        "head_height": round(stature_m - measured["cervicale_height"] - cervical_column, 5),
        "back_depth": round(t7["size"][2] / 2 + 0.060 * k, 5),
        **measured,
        "source": "ANSUR2+BODY+SCALED+BACK",
        "model": model,
    }


def build(data, name, description, sex, which, rom_scale, rom_source, cervical=False):
    """One rig. sex: 'male', 'female' or 'pooled'; which: 'mean' or ('P', p) for the p-th stature percentile."""
    model, _, means = body_model(data, sex)
    stature_m, weight, what = subject(data, model, means, sex, which)
    k = stature_m / means["stature"]
    sources = dict(SOURCES)
    sources["BODY"] = (f"ANSUR II public data, {SEX_TEXT[sex]} ({model['count']} subjects): {what}. Columns: "
                       + ", ".join(f"{f} = {c}" for f, c in MEASUREMENTS)
                       + f", stature = stature, weight_kg = weightkg / 10. Derived: sacrum_height = cervicale_height - "
                       "stacked column C7-T1..L5-S1 (disks + body heights); head_height = stature - cervicale_height "
                       "- cervical column above C7-T1 (cervical rig only). Generated by scripts/make_rigs.py.")
    if rom_source:
        sources["ROM_SCALE"] = rom_source
    names = (CERVICAL_JOINTS if cervical else []) + THORACOLUMBAR_JOINTS
    joints = [joint_record(j, k, rom_scale, rom_source) for j in names]
    vertebrae = vertebra_records(joints, k)
    anthropometry = anthropometry_record(model, names, joints, vertebrae, stature_m, weight, k)
    # Combined source keys ("A+B") get their text joined from the parts; only the keys used are kept.
    for key in [j["source"]["limits"] for j in joints] + [anthropometry["source"]]:
        if key not in sources:
            sources[key] = " ; ".join(sources[p] for p in key.split("+"))
    used = ({j["source"][f] for j in joints for f in j["source"]} | {v["source"] for v in vertebrae}
            | {anthropometry["source"]}
            | {j[f]["source"] for j in joints for f in ("coupling", "posture_limits") if f in j})
    sources = {s: val for s, val in sorted(sources.items()) if s in used}
    return {"name": name, "description": description, "sources": sources, "anthropometry": anthropometry,
            "joints": joints, "vertebrae": vertebrae}


SEX_TEXT = {"male": "male sample", "female": "female sample",
            "pooled": "pooled sample (men and women weighted equally, each sex's rows weighted 1/n)"}


def make_rigs(data):
    return [
        build(data, "adult-average", "Average adult: ANSUR II pooled means (men and women weighted equally); "
              "White & Panjabi ranges.", "pooled", "mean", 1.0, None),
        build(data, "male-95", "95th-percentile-stature male (ANSUR II male stature P95), weight and body "
              "measurements by the male regressions; the body of the paper's Figures 1-6; White & Panjabi ranges.",
              "male", ("P", 95), 1.0, None),
        build(data, "female-5", "5th-percentile-stature female (ANSUR II female stature P5), weight and body "
              "measurements by the female regressions; White & Panjabi ranges.", "female", ("P", 5), 1.0, None),
        build(data, "cervical-25", "Average adult (as adult-average) with the cervical spine: 25 joints "
              "C0_C1..L5_S1, White & Panjabi ranges; not built in, load with --rig rigs/cervical-25.json.",
              "pooled", "mean", 1.0, None, cervical=True),
    ]


def regression_table(data):
    """The Markdown table of every regression's R^2 and residual SD (rigs/README.md, between markers)."""
    lines = ["| measurement (ANSUR II column) | sample | n | R² stature+weight | residual SD mm | R² stature only "
             "| SD mm (stature only) | mean mm |", "|---|---|---|---|---|---|---|---|"]
    for field, col in MEASUREMENTS:
        for sex in ("male", "female", "pooled"):
            model, stats, _ = body_model(data, sex)
            m = model["measurements"][field]
            rows, ws = sample(data, sex)
            mean = weighted_mean([r[col] for r in rows], ws)
            lines.append(f"| `{field}` ({col}) | {sex} | {model['count']} | {m['r2']:.3f} | {m['sd'] * 1000:.1f} | "
                         f"{stats[field]['r2_stature']:.3f} | {stats[field]['sd_stature'] * 1000:.1f} | {mean:.1f} |")
    for sex in ("male", "female", "pooled"):
        model, _, _ = body_model(data, sex)
        w = model["weight_on_stature"]
        lines.append(f"| `weight_kg` on stature (weightkg / 10) | {sex} | {model['count']} | {w['r2']:.3f} (stature "
                     f"only) | {w['sd']:.2f} kg | | | |")
    return "\n".join(lines) + "\n"


BEGIN, END = "<!-- make_rigs.py: regressions -->\n", "<!-- make_rigs.py: end -->\n"


def outputs(data, root):
    """{path: text} of every generated file."""
    out = {}
    for rig in make_rigs(data):
        out[os.path.join(root, "rigs", rig["name"] + ".json")] = json.dumps(rig, indent=2) + "\n"
    readme_path = os.path.join(root, "rigs", "README.md")
    with open(readme_path, encoding="utf-8") as f:
        readme = f.read()
    if BEGIN not in readme or END not in readme:
        sys.exit(f"{readme_path}: the markers {BEGIN.strip()} and {END.strip()} are missing; put them back")
    head, rest = readme.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    out[readme_path] = head + BEGIN + regression_table(data) + END + tail
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ansur", default=None,
                    help="folder of the ANSUR II public CSV files (default ../shared/data/ansur2); without them the "
                         "checked-in extract rigs/ansur/ansur2_torso.csv.gz is used")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; fail if a checked-in file differs from what this script generates")
    args = ap.parse_args()
    root = ROOT
    ansur = args.ansur or default_ansur_dir()
    have_files = os.path.exists(os.path.join(ansur, "ANSUR_II_MALE_Public.csv"))
    if args.ansur and not have_files:
        sys.exit(f"make_rigs.py: no ANSUR II files in {ansur}; give the folder holding ANSUR_II_MALE_Public.csv")
    if have_files:
        data = load_ansur(ansur)
        files = {EXTRACT: extract_bytes(ansur)}
        origin = f"the ANSUR II files in {ansur}"
    elif os.path.exists(EXTRACT):
        data = load_extract()
        files = {}
        origin = "the checked-in ANSUR II extract (the full files were not found, so the extract itself is not re-checked)"
    else:
        sys.exit(f"make_rigs.py: neither the ANSUR II files ({ansur}) nor the extract {EXTRACT} exist")
    files.update(outputs(data, root))
    stale = []
    for path, content in files.items():
        binary = isinstance(content, bytes)
        old = None
        if os.path.exists(path):
            with open(path, "rb" if binary else "r", **({} if binary else {"encoding": "utf-8"})) as f:
                old = f.read()
        if old == content:
            continue
        if args.check:
            stale.append(os.path.relpath(path, root))
        else:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})) as f:
                f.write(content)
            print("wrote", os.path.relpath(path, root))
    if args.check:
        if stale:
            sys.exit("make_rigs.py --check: " + ", ".join(stale) + " differ from the generated text; run "
                     "python3 scripts/make_rigs.py and commit the result")
        print(f"make_rigs.py --check: {len(files)} files match {origin} and the tables in the script")
