"""`thermal-gateway teach --camera NAME` on a gateway with several cameras (docs/cells.md): the teach-in of one
camera, over the real web server (a StaticView of tests/web/two-cameras.yaml)."""

from __future__ import annotations

from gateway.cli import main as cli_main
from tests.web.test_cameras import TWO, two_profile  # noqa: F401 (the fixture's profile)
from tests.web.test_web import published
from tests.web.view import ServerThread, web_server


def test_teach_names_the_camera_and_status_lists_every_camera(capsys) -> None:
    with ServerThread(web_server(two_profile())) as st:
        published(st.view, frames=5, fps=17.4)
        url = st.url("").rstrip("/")
        assert cli_main(["teach", "start", "--url", url, "--confirm-empty"]) == 2  # which camera? (HTTP 400)
        assert "name the one to teach" in capsys.readouterr().err
        assert cli_main(["teach", "start", "--url", url, "--confirm-empty", "--camera", "right"]) == 0
        taken = {name: st.on_loop(c.inbox.take) for name, c in st.commands.camera_commands.items()}
        assert (taken["left"].teach, taken["right"].teach) == (None, "start")
        capsys.readouterr()
        assert cli_main(["teach", "status", "--url", url]) == 0
        out = capsys.readouterr().out
        assert "left: teach-in:" in out and "right: teach-in:" in out
