# Studies that users run on purpose, each its own target (none is part of `all`). The LiDAR
# resolution study (`snakemake --cores 2 resolution_study`; xdmap.studies.resolution): the
# sequence studies.resolution.sequence driven, mapped, labelled, scored and trained at every
# resolution of studies.resolution.lidars, with the main run's detections, poses and split.
from xdmap.studies import resolution

STUDY = resolution.ResolutionStudy.from_config(config)
# resources: those of the main run's rules that do the same work (they cover the paper's sizes;
# measured here on the default seq1 up to 128x1812, results/benchmarks/resolution_*: 0.25-0.8 GB
# and 0.5-4 min), but the training cost: twice the 2.5 GB peak measured at 128x1812


wildcard_constraints:
    lidar="|".join(STUDY.names),


rule resolution_drive:
    input:
        city=city_of,
    output:
        drive=directory("results/studies/resolution/{lidar}/drives/{seq}"),
        simulation="results/studies/resolution/{lidar}/timing/{seq}/simulation.json",
        scan="results/studies/resolution/{lidar}/timing/{seq}/lidar_scan.json",
    log:
        "results/logs/resolution_drive/{lidar}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_drive/{lidar}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=240,
    params:
        sequence=sequence_spec,
        sensors=config["sensors"],
        seed=config["seed"],
        scan_timing_every=STUDY.scan_timing_every,
    script:
        "../scripts/resolution_drive.py"


rule resolution_map:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        detections="results/{seq}/detections.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        map="results/studies/resolution/{lidar}/{seq}/map.parquet",
        rejected="results/studies/resolution/{lidar}/{seq}/map_rejected.parquet",
        timing="results/studies/resolution/{lidar}/timing/{seq}/map_fit.json",
    log:
        "results/logs/resolution_map/{lidar}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_map/{lidar}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        mapping=targets.mapping_params(config),
    script:
        "../scripts/resolution_map.py"


rule resolution_map_quality:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        map="results/studies/resolution/{lidar}/{seq}/map.parquet",
        detections="results/{seq}/detections.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        counts="results/studies/resolution/{lidar}/{seq}/map_quality_counts.parquet",
        errors="results/studies/resolution/{lidar}/{seq}/map_quality_errors.parquet",
    log:
        "results/logs/resolution_map_quality/{lidar}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_map_quality/{lidar}/{seq}.tsv"
    conda:
        ENV
    params:
        evaluation=config["evaluation"],
    script:
        "../scripts/map_quality.py"


rule resolution_labels:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        map="results/studies/resolution/{lidar}/{seq}/map.parquet",
        detections="results/{seq}/detections.parquet",
        poses="results/{seq}/poses.parquet",
        split="results/{seq}/split.parquet",
    output:
        labels="results/studies/resolution/{lidar}/labels/{variant}/{seq}/labels.npz",
        timing="results/studies/resolution/{lidar}/timing/{seq}/rendering_{variant}.json",
    log:
        "results/logs/resolution_labels/{lidar}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_labels/{lidar}/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        labels=targets.label_params(config),
    script:
        "../scripts/resolution_labels.py"


rule resolution_label_quality:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        labels="results/studies/resolution/{lidar}/labels/{variant}/{seq}/labels.npz",
        poses="results/{seq}/poses.parquet",
    output:
        "results/studies/resolution/{lidar}/labels/{variant}/{seq}/quality.json",
    log:
        "results/logs/resolution_label_quality/{lidar}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_label_quality/{lidar}/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        panoptic_min_points=config["labels"]["panoptic_min_points"],
    script:
        "../scripts/label_quality.py"


rule resolution_label_breakdown:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        labels="results/studies/resolution/{lidar}/labels/{variant}/{seq}/labels.npz",
        map="results/studies/resolution/{lidar}/{seq}/map.parquet",
        errors="results/studies/resolution/{lidar}/{seq}/map_quality_errors.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        distance="results/studies/resolution/{lidar}/labels/{variant}/{seq}/breakdown_distance.parquet",
        losses="results/studies/resolution/{lidar}/labels/{variant}/{seq}/breakdown_losses.parquet",
    log:
        "results/logs/resolution_label_breakdown/{lidar}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_label_breakdown/{lidar}/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        labels=targets.label_params(config),
        bin_m=config["evaluation"]["breakdown_bin_m"],
        bins=config["evaluation"]["breakdown_bins"],
    script:
        "../scripts/label_breakdown.py"


rule resolution_training_cost:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        labels="results/studies/resolution/{lidar}/labels/{variant}/{seq}/labels.npz",
        split="results/{seq}/split.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        "results/studies/resolution/{lidar}/training/{task}/{variant}/{seq}.json",
    log:
        "results/logs/resolution_training_cost/{lidar}/{task}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_training_cost/{lidar}/{task}/{variant}/{seq}.tsv"
    conda:
        ENV
    threads: config["training"]["threads"]
    resources:
        mem_mb=5000,
        runtime=60,
    params:
        training=config["training"],
        steps=STUDY.train_steps,
        seed=config["seed"],
    script:
        "../scripts/resolution_training_cost.py"


rule resolution_summary:
    input:
        drive="results/studies/resolution/{lidar}/drives/{seq}",
        quality="results/studies/resolution/{lidar}/labels/{variant}/{seq}/quality.json",
        counts="results/studies/resolution/{lidar}/{seq}/map_quality_counts.parquet",
        errors="results/studies/resolution/{lidar}/{seq}/map_quality_errors.parquet",
        distance="results/studies/resolution/{lidar}/labels/{variant}/{seq}/breakdown_distance.parquet",
        timings=[
            "results/studies/resolution/{lidar}/timing/{seq}/simulation.json",
            "results/studies/resolution/{lidar}/timing/{seq}/lidar_scan.json",
            "results/studies/resolution/{lidar}/timing/{seq}/map_fit.json",
            "results/studies/resolution/{lidar}/timing/{seq}/rendering_{variant}.json",
        ],
        costs=expand(
            "results/studies/resolution/{{lidar}}/training/{task}/{{variant}}/{{seq}}.json",
            task=targets.TASKS,
        ),
    output:
        "results/studies/resolution/{lidar}/summary/{variant}/{seq}.json",
    log:
        "results/logs/resolution_summary/{lidar}/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/resolution_summary/{lidar}/{variant}/{seq}.tsv"
    conda:
        ENV
    script:
        "../scripts/resolution_summary.py"


rule resolution_table:
    input:
        summaries=expand(
            "results/studies/resolution/{lidar}/summary/{variant}/{seq}.json",
            lidar=STUDY.names,
            variant=STUDY.variant,
            seq=STUDY.sequence,
        ),
        splits=resolution.split_inputs(config),
    output:
        csv=report(
            "results/tables/resolution_study.csv",
            caption="../report/resolution_study.rst",
            category="Studies",
        ),
        md="results/tables/resolution_study.md",
        distance_csv=report(
            "results/tables/resolution_by_distance.csv",
            caption="../report/resolution_study.rst",
            category="Studies",
        ),
        distance_md="results/tables/resolution_by_distance.md",
        figure=report(
            "results/figures/resolution_study.png",
            caption="../report/resolution_study.rst",
            category="Studies",
        ),
    log:
        "results/logs/resolution_table.log",
    benchmark:
        "results/benchmarks/resolution_table.tsv"
    conda:
        ENV
    params:
        order=STUDY.names,
        baseline=STUDY.baseline.name,
        variant=STUDY.variant,
        sequence=STUDY.sequence,
        training=config["training"],
    script:
        "../scripts/resolution_table.py"


rule resolution_study:
    input:
        STUDY.outputs(),
