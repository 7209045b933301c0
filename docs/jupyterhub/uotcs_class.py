# UOTCS Lab's class service for JupyterHub: the instructor's desk across every student's lab.
# A jupyterhub_config.py fragment (The Littlest JupyterHub: copy it to
# /opt/tljh/config/jupyterhub_config.d/uotcs_class.py, then `sudo tljh-config reload hub`).
# docs/jupyterhub.md explains each part; tests/browser/test_jupyterhub_browser.py runs it on a real hub.
import os
import sys

c = get_config()  # noqa: F821 -- JupyterHub's config object (the same one in every config file)

# The Python where uotcs-lab is installed with its [jupyterhub] extra (TLJH: the users' environment).
UOTCS_PYTHON = os.environ.get(
    "UOTCS_PYTHON", "/opt/tljh/user/bin/python" if os.path.exists("/opt/tljh") else sys.executable
)
UOTCS_CLASS_PORT = int(os.environ.get("UOTCS_CLASS_PORT", "10101"))  # loopback only: the hub's proxy serves it
UOTCS_LESSONS = os.environ.get("UOTCS_LESSONS", "")  # the course's shared lessons folder ("" = the shipped lessons)
UOTCS_INSTRUCTORS = "instructors"  # the hub group whose members (and the hub's admins) get the desk

c.JupyterHub.services.append(
    {
        "name": "uotcs-class",
        "url": f"http://127.0.0.1:{UOTCS_CLASS_PORT}",
        "command": [UOTCS_PYTHON, "-m", "uotcs_lab.classroom.course_service", "--instructors", UOTCS_INSTRUCTORS]
        + (["--lessons", UOTCS_LESSONS] if UOTCS_LESSONS else []),
        "oauth_no_confirm": True,  # the course's own desk: no "authorize access" page
        "display": True,  # listed in the hub's Services menu
    }
)
c.JupyterHub.load_roles.extend(
    [
        # Every user may reach the service (instructors open the desk; the service checks the group) ...
        {"name": "user", "scopes": ["self", "access:services!service=uotcs-class"]},
        # ... and so may the token of each user's server, which the lab finds in JUPYTERHUB_API_TOKEN.
        {
            "name": "server",
            "scopes": ["users:activity!user", "access:servers!server", "access:services!service=uotcs-class"],
        },
        # The service asks the hub who is an admin or in the instructors group.
        {"name": "uotcs-class-service", "services": ["uotcs-class"], "scopes": ["read:users", "read:groups"]},
    ]
)
# Every student's lab finds the service here (uotcs-lab reads it at start) and the shared lessons.
c.Spawner.environment.update(
    {"UOTCS_CLASS_URL": f"http://127.0.0.1:{UOTCS_CLASS_PORT}/services/uotcs-class/"}
    | ({"UOTCS_LAB_LESSONS": UOTCS_LESSONS} if UOTCS_LESSONS else {})
)
