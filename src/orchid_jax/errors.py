"""A bad setting, told in the words of whoever set it.

The library names its own arguments (``devices``, ``out``); the command line names its flags
(``--devices``, ``--resume``). A :class:`SettingError`'s message is a template whose
``{name}`` fields are the settings it mentions: ``str(e)`` spells them as the library's
argument names, :meth:`SettingError.spelled` as the caller's (the CLI passes its flags).
"""

from __future__ import annotations

__all__ = ["SettingError"]


class SettingError(ValueError):
    """A ValueError about settings named by ``{name}`` fields of its template.

    Args:
      template: the message, with a ``{name}`` field for each setting it mentions.
      **values: text for other fields of the template (paths, numbers).
    """

    def __init__(self, template: str, **values):
        self.template = template
        self.values = values
        super().__init__(self.spelled({}))

    def spelled(self, names: dict[str, str]) -> str:
        """The message with each setting spelled as ``names`` says (else its own name).

        Args:
          names: setting name -> how the caller spells it (``{"devices": "--devices"}``).
        """
        class Spell(dict):
            def __missing__(self, key):
                return names.get(key, key)

        return self.template.format_map(Spell(self.values))
