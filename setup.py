"""modal_servo: ament_python package; also a plain pip package (console_scripts)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "modal_servo"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
        (f"share/{PACKAGE}/config/tasks", glob("config/tasks/*.yaml")),
        (f"share/{PACKAGE}/bags", glob("bags/*.md")),
    ]
    + [
        (f"share/{PACKAGE}/{folder}", glob(f"{folder}/*"))
        for folder in sorted(p.rstrip("/") for p in glob("bags/*/"))
    ],
    install_requires=["numpy", "scipy", "pyyaml", "scikit-fem", "mcap", "rosbags", "matplotlib"],
    extras_require={"test": ["pytest", "hypothesis"]},
    zip_safe=True,
    maintainer="modal_servo developers",
    maintainer_email="modal-servo@example.com",
    description="Modal-graph 3D shape servoing of deformable objects from raw point clouds",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            f"servo_node = {PACKAGE}.ros.servo_node:main",
            f"sim_cell = {PACKAGE}.ros.sim_cell_node:main",
            f"bag_recorder = {PACKAGE}.ros.bag_recorder:main",
            f"bag_player = {PACKAGE}.ros.bag_player:main",
            f"segmenter_node = {PACKAGE}.ros.segmenter_node:main",
            f"task_runner = {PACKAGE}.ros.task_runner:main",
            f"modal-servo = {PACKAGE}.cli:main",
        ],
    },
)
