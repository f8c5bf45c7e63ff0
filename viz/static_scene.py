"""An in-process meshcat window that only records a scene and exports it as HTML.

``meshcat.Visualizer()`` normally spawns a ZMQ + web server subprocess bound to
127.0.0.1 and forwards each command to it; ``static_html()`` then asks that
server for the scene. To write a static page we need none of this: the
:class:`StaticSceneWindow` below plays the server's part in-process. It keeps
the same scene tree (``meshcat.servers.tree``) and emits the same embedded
commands (as ``meshcat.servers.zmqserver.create_command``) as meshcat's own
``get_scene``, so the page is what meshcat would have produced, with

* no subprocess, no port and no socket to close, and nothing left running;
* animations emitted after every object, so a clip always binds to the final
  scene node (meshcat walks the tree root-first and emits the root's animation
  before the objects it animates).
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

#: The viewer bundle that meshcat's server inlines in its static pages.
VIEWER_SCRIPT = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"


def create_command(data: bytes) -> str:
    """Return the JavaScript replaying one msgpack'd command (as ``meshcat.servers.zmqserver``).

    Copied rather than imported: importing the server module pulls tornado and
    a deprecated pyzmq event loop just for these three lines.
    """
    encoded = base64.b64encode(data).decode("utf-8")
    return f"""
fetch("data:application/octet-binary;base64,{encoded}")
    .then(res => res.arrayBuffer())
    .then(buffer => viewer.handle_command_bytearray(new Uint8Array(buffer)));
"""


_PAGE = """<!DOCTYPE html>
<html>
  <head><meta charset="utf-8"><title>{title}</title></head>
  <body>
    <div id="meshcat-pane"></div>
    <script>
{library}
    </script>
    <script>
      var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
    </script>
    <style>
      body {{ margin: 0; }}
      #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
    </style>
  </body>
</html>
"""


class StaticSceneWindow:
    """Stands in for ``meshcat.visualizer.ViewerWindow``; records commands in memory.

    Args:
        title: the HTML page title.
    """

    def __init__(self, title: str = "symmo"):
        self.title = title
        self.tree = SceneTree()
        self.animations: list[bytes] = []
        self.web_url = None

    def send(self, command) -> None:
        """Apply one meshcat command (``SetObject``, ``SetTransform``...) to the tree."""
        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        if kind == "set_animation":
            self.animations.append(packed)
            return
        path = [part for part in data["path"].split("/") if part]
        if kind == "delete":
            if not path:
                self.tree = SceneTree()
            else:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        else:
            raise ValueError(f"meshcat command {kind!r} cannot be recorded in a static page")

    def get_scene(self) -> str:
        """Return the self-contained HTML page (viewer library and scene inlined)."""
        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(create_command(node.object))
            commands.extend(create_command(prop) for prop in node.properties)
            if node.transform is not None:
                commands.append(create_command(node.transform))
        commands.extend(create_command(animation) for animation in self.animations)
        library = VIEWER_SCRIPT.read_text(encoding="utf-8")
        return _PAGE.format(title=html.escape(self.title), library=library, commands="".join(commands))

    def close(self) -> None:
        """Nothing to release: there is no server."""


def static_visualizer(title: str = "symmo") -> meshcat.Visualizer:
    """Return a ``meshcat.Visualizer`` that records into a :class:`StaticSceneWindow`.

    ``vis.static_html()`` returns the page; no server is started.
    """
    return meshcat.Visualizer(window=StaticSceneWindow(title))
