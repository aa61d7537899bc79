"""colcon / ament_python build of amb_controller_node (entry points are in setup.cfg)."""

from setuptools import find_packages, setup

PACKAGE = "amb_controller_node"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ntzcb-sil developers",
    maintainer_email="dev@ntzcb-sil.invalid",
    description="Discrete PID AMB controller node of ntzcb-sil",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
)
